/* rt_options.h - command-line flags and config file of the nmpcgen runtime (docs/runtime.md). */
#ifndef RT_OPTIONS_H
#define RT_OPTIONS_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define RT_PATH_MAX 512

enum { RT_MODE_SPEC = -1, RT_MODE_SQP = 0, RT_MODE_RTI = 1 };
enum { RT_PAYLOAD_AUTO = -1, RT_PAYLOAD_F64 = 0, RT_PAYLOAD_F32 = 1 };

typedef struct {
    char bind_addr[64];           /* IPv4 address to bind, default 0.0.0.0 */
    int port;                     /* UDP port, default 5005; 0 = ephemeral (see port_file) */
    char ecu_addr[64];            /* the one IPv4 address allowed to send; "any" disables the check */
    int ecu_port;                 /* its source port, -1 = any port */
    double deadline_ms;           /* from reception to reply; default 22 */
    int mode;                     /* RT_MODE_*: solver mode, default the spec's */
    int max_iterations;           /* SQP iteration limit, -1 = the spec's */
    int qp_max_iterations;        /* QP iteration limit, -1 = the spec's */
    int payload;                  /* RT_PAYLOAD_*: accepted payload format, default auto (reply in kind) */
    double max_abs;               /* plausibility bound on every received real, default 1e6 */
    double input_tolerance;       /* relative slack on the hardware bounds of u_applied, default 1e-6 */
    double plausibility_margin;   /* y_meas and y_ref limits: the spec's output range widened by this
                                     fraction of its span on each side, default 0.5 */
    double max_step;              /* largest change of y_meas between accepted cycles, as a fraction of the
                                     output's span; default 1.0, 0 = off */
    char key_path[RT_PATH_MAX];   /* shared key file (hex); empty = no MAC */
    double session_timeout_ms;    /* an idle session may be replaced by a RESTART without proof, default 500 */
    int rt_priority;              /* SCHED_FIFO priority 1..99, 0 = off */
    int mlockall;                 /* lock all memory */
    int cpu;                      /* CPU affinity, -1 = off */
    char log_path[RT_PATH_MAX];   /* per-cycle CSV log, empty = off */
    long long log_max_bytes;      /* size of one log file before it is rotated to <log>.1 */
    double stats_interval_s;      /* periodic statistics line on stderr, 0 = off */
    char port_file[RT_PATH_MAX];  /* write the bound port here once listening (for tests) */
    int quiet;                    /* no periodic or start-up messages */
    char config_path[RT_PATH_MAX];
} rt_options;

void rt_options_defaults(rt_options *o);

/* Parses argv (and the file of --config, whose values the command line overrides). Returns 0 on
 * success, 1 if --help was given (usage written to err), -1 on an error, with a message naming the flag
 * or the config key and line in err. */
int rt_options_parse(int argc, char **argv, rt_options *o, char *err, size_t errlen);

/* Applies one key = value (the long flag name without dashes); returns 0 or -1 with a message. */
int rt_options_set(rt_options *o, const char *key, const char *value, char *err, size_t errlen);

/* Reads a config file: "key = value" lines, '#' comments, blank lines. */
int rt_options_load_file(rt_options *o, const char *path, char *err, size_t errlen);

const char *rt_options_usage(void);

#ifdef __cplusplus
}
#endif

#endif
