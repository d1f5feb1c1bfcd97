/* rt_options.c - flags and config file of the nmpcgen runtime. C99 + POSIX. */
#define _POSIX_C_SOURCE 200809L
#include "rt_options.h"

#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char usage_text[] =
    "usage: nmpc_runtime [options]\n"
    "  --config FILE          key = value file (keys are the flag names below); flags override it\n"
    "  --bind ADDR            IPv4 address to listen on (default 0.0.0.0)\n"
    "  --port N               UDP port (default 5005; 0 = ephemeral, see --port-file)\n"
    "  --ecu ADDR[:PORT]      the only sender accepted (required; 'any' disables the check)\n"
    "  --deadline-ms X        reception-to-reply deadline; a later solve sends the fallback (default 22)\n"
    "  --mode sqp|rti|spec    solver mode (default: the spec's)\n"
    "  --max-iterations N     SQP iteration limit (default: the spec's)\n"
    "  --qp-max-iterations N  QP iteration limit (default: the spec's)\n"
    "  --payload auto|f64|f32 accepted payload format; auto replies in the request's (default auto)\n"
    "  --max-abs X            plausibility bound on every received value (default 1e6)\n"
    "  --input-tolerance X    relative slack of the applied inputs' hardware bounds (default 1e-6)\n"
    "  --plausibility-margin X  measurement/reference limits: the spec's output range widened by X\n"
    "                         times its span on each side (default 0.5)\n"
    "  --max-step X           largest change of a measurement per cycle, times its span (default 1; 0 off)\n"
    "  --key FILE             shared key (hex, 32..128 digits, mode 0600): a MAC on every datagram\n"
    "  --session-timeout-ms X a session idle this long may be replaced without proof (default 500)\n"
    "  --rt-priority N        SCHED_FIFO priority 1..99 (0 = off, default)\n"
    "  --mlockall             lock current and future memory (mlockall)\n"
    "  --cpu N                pin the process to CPU N (Linux; -1 = off, default)\n"
    "  --log FILE             per-cycle CSV log\n"
    "  --log-max-bytes N      rotate the log to FILE.1 at this size (default 67108864; min 4096)\n"
    "  --stats-interval S     statistics line on stderr every S seconds (0 = off, default)\n"
    "  --port-file FILE       write the bound UDP port to FILE once listening\n"
    "  --quiet                no start-up or periodic messages\n"
    "  --help                 this text\n";

const char *rt_options_usage(void) { return usage_text; }

void rt_options_defaults(rt_options *o)
{
    memset(o, 0, sizeof *o);
    strcpy(o->bind_addr, "0.0.0.0");
    o->port = 5005;
    o->ecu_port = -1;
    o->deadline_ms = 22.0;
    o->mode = RT_MODE_SPEC;
    o->max_iterations = -1;
    o->qp_max_iterations = -1;
    o->payload = RT_PAYLOAD_AUTO;
    o->max_abs = 1e6;
    o->input_tolerance = 1e-6;
    o->plausibility_margin = 0.5;
    o->max_step = 1.0;
    o->session_timeout_ms = 500.0;
    o->cpu = -1;
    o->log_max_bytes = 64LL * 1024 * 1024;
}

static int fail(char *err, size_t n, const char *key, const char *what, const char *value)
{
    /* a message longer than err is cut: its start names the key */
    if (err && n && snprintf(err, n, "%s: %s, got '%s'", key, what, value ? value : "") >= (int)n)
        err[n - 1] = '\0';
    return -1;
}

static int parse_ll(const char *v, long long lo, long long hi, long long *out)
{
    char *end;
    long long x;
    if (!v || !*v)
        return -1;
    errno = 0;
    x = strtoll(v, &end, 10);
    if (errno || *end || x < lo || x > hi)
        return -1;
    *out = x;
    return 0;
}

static int parse_double(const char *v, double lo, double hi, double *out)
{
    char *end;
    double x;
    if (!v || !*v)
        return -1;
    errno = 0;
    x = strtod(v, &end);
    if (errno || *end || !isfinite(x) || x < lo || x > hi)
        return -1;
    *out = x;
    return 0;
}

static int parse_bool(const char *v, int *out)
{
    if (!strcmp(v, "1") || !strcmp(v, "true") || !strcmp(v, "yes") || !strcmp(v, "on"))
        *out = 1;
    else if (!strcmp(v, "0") || !strcmp(v, "false") || !strcmp(v, "no") || !strcmp(v, "off"))
        *out = 0;
    else
        return -1;
    return 0;
}

static int valid_ipv4(const char *s)
{
    struct in_addr a;
    return inet_pton(AF_INET, s, &a) == 1;
}

static int copy_str(char *dst, size_t cap, const char *v)
{
    size_t n = strlen(v);
    if (n >= cap)
        return -1;
    memcpy(dst, v, n + 1);
    return 0;
}

/* real-valued options with a plain range: key, field, range, message */
static const struct {
    const char *key;
    size_t offset;
    double lo, hi;
    const char *what;
} real_options[] = {
    {"plausibility-margin", offsetof(rt_options, plausibility_margin), 0.0, 100.0, "expected a number in 0..100"},
    {"max-step", offsetof(rt_options, max_step), 0.0, 1000.0, "expected a number in 0..1000 (0 = off)"},
    {"session-timeout-ms", offsetof(rt_options, session_timeout_ms), 1.0, 600000.0,
     "expected milliseconds in 1..600000"},
};

int rt_options_set(rt_options *o, const char *key, const char *v, char *err, size_t n)
{
    long long ll;
    double d;
    size_t i;
    if (!v)
        v = "";
    for (i = 0; i < sizeof real_options / sizeof real_options[0]; ++i)
        if (!strcmp(key, real_options[i].key)) {
            if (parse_double(v, real_options[i].lo, real_options[i].hi, &d))
                return fail(err, n, key, real_options[i].what, v);
            *(double *)(void *)((char *)o + real_options[i].offset) = d;
            return 0;
        }
    if (!strcmp(key, "bind")) {
        if (copy_str(o->bind_addr, sizeof o->bind_addr, v) || !valid_ipv4(v))
            return fail(err, n, "bind", "expected an IPv4 address", v);
    } else if (!strcmp(key, "port")) {
        if (parse_ll(v, 0, 65535, &ll))
            return fail(err, n, "port", "expected an integer 0..65535", v);
        o->port = (int)ll;
    } else if (!strcmp(key, "ecu")) {
        char host[64];
        const char *colon = strchr(v, ':');
        if (!strcmp(v, "any")) {
            strcpy(o->ecu_addr, "any");
            o->ecu_port = -1;
            return 0;
        }
        if (colon) {
            size_t hl = (size_t)(colon - v);
            if (hl >= sizeof host)
                return fail(err, n, "ecu", "expected ADDR[:PORT] with an IPv4 address", v);
            memcpy(host, v, hl);
            host[hl] = '\0';
            if (parse_ll(colon + 1, 1, 65535, &ll))
                return fail(err, n, "ecu", "expected ADDR[:PORT] with a port 1..65535", v);
        } else {
            if (strlen(v) >= sizeof host)
                return fail(err, n, "ecu", "expected ADDR[:PORT] with an IPv4 address", v);
            strcpy(host, v);
            ll = -1;
        }
        if (!valid_ipv4(host))
            return fail(err, n, "ecu", "expected ADDR[:PORT] with an IPv4 address (or 'any')", v);
        strcpy(o->ecu_addr, host);
        o->ecu_port = (int)ll;
    } else if (!strcmp(key, "deadline-ms")) {
        if (parse_double(v, 0.001, 60000.0, &d))
            return fail(err, n, "deadline-ms", "expected milliseconds in 0.001..60000", v);
        o->deadline_ms = d;
    } else if (!strcmp(key, "mode")) {
        if (!strcmp(v, "sqp"))
            o->mode = RT_MODE_SQP;
        else if (!strcmp(v, "rti"))
            o->mode = RT_MODE_RTI;
        else if (!strcmp(v, "spec"))
            o->mode = RT_MODE_SPEC;
        else
            return fail(err, n, "mode", "expected sqp, rti or spec", v);
    } else if (!strcmp(key, "max-iterations")) {
        if (parse_ll(v, 1, 1000, &ll))
            return fail(err, n, "max-iterations", "expected an integer 1..1000", v);
        o->max_iterations = (int)ll;
    } else if (!strcmp(key, "qp-max-iterations")) {
        if (parse_ll(v, 1, 10000, &ll))
            return fail(err, n, "qp-max-iterations", "expected an integer 1..10000", v);
        o->qp_max_iterations = (int)ll;
    } else if (!strcmp(key, "payload")) {
        if (!strcmp(v, "auto"))
            o->payload = RT_PAYLOAD_AUTO;
        else if (!strcmp(v, "f64"))
            o->payload = RT_PAYLOAD_F64;
        else if (!strcmp(v, "f32"))
            o->payload = RT_PAYLOAD_F32;
        else
            return fail(err, n, "payload", "expected auto, f64 or f32", v);
    } else if (!strcmp(key, "max-abs")) {
        if (parse_double(v, 1e-300, 1e300, &d))
            return fail(err, n, "max-abs", "expected a positive number", v);
        o->max_abs = d;
    } else if (!strcmp(key, "input-tolerance")) {
        if (parse_double(v, 0.0, 1.0, &d))
            return fail(err, n, "input-tolerance", "expected a number in 0..1", v);
        o->input_tolerance = d;
    } else if (!strcmp(key, "key")) {
        if (!*v || copy_str(o->key_path, sizeof o->key_path, v))
            return fail(err, n, "key", "expected a file name (at most 511 bytes)", v);
    } else if (!strcmp(key, "rt-priority")) {
        if (parse_ll(v, 0, 99, &ll))
            return fail(err, n, "rt-priority", "expected an integer 0..99", v);
        o->rt_priority = (int)ll;
    } else if (!strcmp(key, "mlockall")) {
        if (parse_bool(v, &o->mlockall))
            return fail(err, n, "mlockall", "expected true or false", v);
    } else if (!strcmp(key, "cpu")) {
        if (parse_ll(v, -1, 4095, &ll))
            return fail(err, n, "cpu", "expected a CPU number 0..4095 or -1", v);
        o->cpu = (int)ll;
    } else if (!strcmp(key, "log")) {
        if (copy_str(o->log_path, sizeof o->log_path, v))
            return fail(err, n, "log", "path too long", v);
    } else if (!strcmp(key, "log-max-bytes")) {
        if (parse_ll(v, 4096, (long long)1 << 50, &ll))
            return fail(err, n, "log-max-bytes", "expected an integer >= 4096", v);
        o->log_max_bytes = ll;
    } else if (!strcmp(key, "stats-interval")) {
        if (parse_double(v, 0.0, 1e6, &d))
            return fail(err, n, "stats-interval", "expected seconds >= 0", v);
        o->stats_interval_s = d;
    } else if (!strcmp(key, "port-file")) {
        if (copy_str(o->port_file, sizeof o->port_file, v))
            return fail(err, n, "port-file", "path too long", v);
    } else if (!strcmp(key, "quiet")) {
        if (parse_bool(v, &o->quiet))
            return fail(err, n, "quiet", "expected true or false", v);
    } else {
        if (err && n)
            snprintf(err, n, "%s: unknown option (see --help)", key);
        return -1;
    }
    return 0;
}

static char *trim(char *s)
{
    char *e;
    while (isspace((unsigned char)*s))
        ++s;
    e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1]))
        *--e = '\0';
    return s;
}

int rt_options_load_file(rt_options *o, const char *path, char *err, size_t n)
{
    char line[1024], msg[600];
    int lineno = 0;
    FILE *f = fopen(path, "r");
    if (!f) {
        if (err && n)
            snprintf(err, n, "config: cannot open '%s': %s", path, strerror(errno));
        return -1;
    }
    while (fgets(line, sizeof line, f)) {
        char *s, *eq, *key, *val, *hash;
        ++lineno;
        if (!strchr(line, '\n') && !feof(f)) {
            if (err && n)
                snprintf(err, n, "config %s line %d: line too long", path, lineno);
            fclose(f);
            return -1;
        }
        hash = strchr(line, '#');
        if (hash)
            *hash = '\0';
        s = trim(line);
        if (!*s)
            continue;
        eq = strchr(s, '=');
        if (!eq) {
            if (err && n)
                snprintf(err, n, "config %s line %d: expected 'key = value', got '%s'", path, lineno, s);
            fclose(f);
            return -1;
        }
        *eq = '\0';
        key = trim(s);
        val = trim(eq + 1);
        if (!strcmp(key, "config") || !strcmp(key, "help") ||
            rt_options_set(o, key, val, msg, sizeof msg)) {
            if (!strcmp(key, "config") || !strcmp(key, "help"))
                snprintf(msg, sizeof msg, "%s: not allowed in a config file", key);
            if (err && n)
                snprintf(err, n, "config %s line %d: key %s", path, lineno, msg);
            fclose(f);
            return -1;
        }
    }
    fclose(f);
    return 0;
}

static int is_bool_flag(const char *key) { return !strcmp(key, "mlockall") || !strcmp(key, "quiet"); }

int rt_options_parse(int argc, char **argv, rt_options *o, char *err, size_t n)
{
    int i, pass;
    char msg[600];
    /* pass 0: --help and --config; pass 1: everything else, overriding the file */
    for (pass = 0; pass < 2; ++pass) {
        for (i = 1; i < argc; ++i) {
            const char *arg = argv[i];
            char key[64];
            const char *val = NULL;
            const char *eq;
            size_t kl;
            if (strncmp(arg, "--", 2) != 0) {
                if (pass == 0) {
                    if (err && n)
                        snprintf(err, n, "unexpected argument '%s' (options start with --)", arg);
                    return -1;
                }
                continue;
            }
            arg += 2;
            eq = strchr(arg, '=');
            kl = eq ? (size_t)(eq - arg) : strlen(arg);
            if (kl >= sizeof key) {
                if (err && n)
                    snprintf(err, n, "unknown option '--%s'", arg);
                return -1;
            }
            memcpy(key, arg, kl);
            key[kl] = '\0';
            if (!strcmp(key, "help")) {
                if (err && n)
                    snprintf(err, n, "%s", usage_text);
                return 1;
            }
            if (eq)
                val = eq + 1;
            else if (is_bool_flag(key))
                val = "true";
            else if (i + 1 < argc)
                val = argv[++i];
            else {
                if (err && n)
                    snprintf(err, n, "--%s: missing value", key);
                return -1;
            }
            if (!strcmp(key, "config")) {
                if (pass == 0) {
                    if (copy_str(o->config_path, sizeof o->config_path, val))
                        return fail(err, n, "--config", "path too long", val);
                    if (rt_options_load_file(o, val, err, n))
                        return -1;
                }
                continue;
            }
            if (pass == 1 && rt_options_set(o, key, val, msg, sizeof msg)) {
                if (err && n)
                    snprintf(err, n, "--%s", msg);
                return -1;
            }
        }
    }
    if (!o->ecu_addr[0]) {
        if (err && n)
            snprintf(err, n, "--ecu: required (the ECU's IPv4 address, or 'any' for a bench test)");
        return -1;
    }
    return 0;
}
