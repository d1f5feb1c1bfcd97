/* rt_server.h - the runtime's per-datagram logic: checks, observer, solver worker with a deadline, fallback.
 *
 * Model-agnostic: rt_server.c is compiled once per spec against nmpc_binding.h (NMPC(x) -> <name>_x), and
 * this header exposes nothing of the model. The socket loop (rt_main.c) and the unit tests drive it through
 * rt_server_handle(), one datagram at a time.
 */
#ifndef RT_SERVER_H
#define RT_SERVER_H

#include <stddef.h>
#include <stdint.h>
#include <sys/socket.h>

#include "nmpc_proto.h"
#include "rt_options.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Why a datagram was dropped. The first nine follow enum nmpc_proto_result (index = result - 1). */
enum rt_drop_reason {
    RT_DROP_SHORT,
    RT_DROP_MAGIC,
    RT_DROP_VERSION,
    RT_DROP_FORMAT,
    RT_DROP_LONG,
    RT_DROP_LENGTH,
    RT_DROP_CRC,
    RT_DROP_HASH,
    RT_DROP_NONFINITE,
    RT_DROP_RANGE,   /* a value beyond --max-abs, or an applied input outside the hardware bounds */
    RT_DROP_FOREIGN, /* not from the configured ECU address */
    RT_DROP_STALE,   /* sequence number not within RT_SEQ_WINDOW after the last accepted one */
    RT_DROP_SESSION, /* another session without RESTART, a retired one, or a RESTART without proof */
    RT_DROP_AUTH,    /* with a key: no valid MAC tag */
    RT_DROP_IMPLAUSIBLE, /* a measurement or reference outside its plausibility limits, or a measurement
                            that moved more than --max-step since the last accepted cycle */
    RT_DROP_COUNT
};

/* Same session: seq is accepted if it is 1..RT_SEQ_WINDOW ahead of the last accepted one (mod 2^32). */
#define RT_SEQ_WINDOW 256u

typedef struct {
    unsigned long long rx, accepted, replies, dropped;
    unsigned long long drop[RT_DROP_COUNT];
    unsigned long long fallbacks, deadline_misses, solver_failures, busy, restarts, resets, disabled;
    unsigned long long seq_gaps; /* sequence numbers skipped within a session (lost on the way) */
    unsigned long long stale_requests; /* accepted requests that waited in the queue past their deadline */
    unsigned long long kernel_drops;   /* dropped by the kernel: the socket filter, a full queue */
    double solve_sum_s, solve_max_s, turnaround_max_s, prepare_max_s, queue_max_s;
    unsigned long long solves;
} rt_counters;

/* What happened to one datagram, for the CSV log. */
typedef struct {
    double t_rx;        /* monotonic seconds: arrival at the socket */
    double queue_s;     /* arrival to rt_server_handle */
    int accepted;       /* 0: dropped (drop_reason says why) */
    int drop_reason;
    uint32_t session, seq, cycle;
    unsigned req_flags, rep_flags;
    int status;         /* solver status, -1 none */
    int sqp_iterations, qp_iterations;
    double solve_s, turnaround_s;
    const double *u;    /* the control sent (nu entries) */
    int nu;
} rt_cycle_record;

typedef struct rt_server rt_server;

/* Creates the server (one allocation, at start-up) and starts the solver thread. NULL + message on error. */
rt_server *rt_server_create(const rt_options *o, char *err, size_t errlen);
void rt_server_destroy(rt_server *s);

const nmpc_layout *rt_server_layout(const rt_server *s);
const char *rt_server_spec_name(void);
const char *rt_server_spec_hash(void);
const rt_counters *rt_server_counters(const rt_server *s);

/* Handles one received datagram. t_rx: its arrival at the socket on rt_now()'s clock (the kernel's time
 * stamp; the deadline runs from it). Returns the length of the reply written to out (0: dropped, no
 * reply). rec (may be NULL) receives what happened. The checks run in docs/protocol.md's order; a dropped
 * datagram changes nothing but the counters. */
size_t rt_server_handle(rt_server *s, const uint8_t *buf, size_t len, const struct sockaddr *src,
                        socklen_t srclen, double t_rx, uint8_t *out, size_t cap, rt_cycle_record *rec);

/* The deadline can be changed between datagrams (same thread as rt_server_handle). */
void rt_server_set_deadline(rt_server *s, double deadline_ms);
/* The kernel's drop counter of the socket (SO_RXQ_OVFL), reported in the counters and replies. */
void rt_server_set_kernel_drops(rt_server *s, unsigned long long n);
/* The inputs' hardware bounds and the outputs' plausibility limits (nu and ny entries). */
void rt_server_input_bounds(const rt_server *s, double *lo, double *hi);
void rt_server_output_limits(const rt_server *s, double *lo, double *hi);
/* Test hook: the number of sessions retired so far (the index of the retired-session ring). */
void rt_server_test_set_retired_count(rt_server *s, unsigned long long n);
/* The plan the runtime holds for the fallback: up to max_stages stages of nu inputs, row-major.
 * Returns the number of stages written (0 if there is no plan). */
int rt_server_fallback_plan(const rt_server *s, double *plan, int max_stages);

/* One line of statistics, "key=value" tokens separated by spaces. */
void rt_server_format_stats(const rt_server *s, char *buf, size_t n);
/* CSV header and one CSV line of a record. */
void rt_server_log_header(const rt_server *s, char *buf, size_t n);
void rt_server_format_record(const rt_cycle_record *r, char *buf, size_t n);

const char *rt_drop_reason_name(int reason);
double rt_now(void); /* CLOCK_MONOTONIC seconds */

#ifdef __cplusplus
}
#endif

#endif
