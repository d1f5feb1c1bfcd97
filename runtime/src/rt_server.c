/* rt_server.c - per-datagram logic of the nmpcgen runtime. C99 + POSIX threads.
 *
 * The generated solver is reached only through nmpc_binding.h: NMPC(x) names <name>_x and NMPC_UP(X)
 * names <NAME>_X of the spec this object is compiled for (runtime/CMakeLists.txt generates the binding).
 *
 * Threads: the thread calling rt_server_handle() ("main") owns the checks, the observer, the sequence
 * state and the fallback plan; a solver thread owns the solver. Main hands it one job per accepted cycle
 * and waits for the result until the deadline; a late result is discarded and the fallback sent.
 */
#define _POSIX_C_SOURCE 200809L
#include "rt_server.h"

#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nmpc_binding.h"
#include "rt_key.h"

#define NU NMPC_UP(NU)
#define NY NMPC_UP(NY)
#define NX NMPC_UP(NX)
#define NH NMPC_UP(N)
#define NREF (NH + 1)
#define RETIRED_SESSIONS 8

/* the spec's output ranges {lo, hi} in output order (lo >= hi: the spec gives none) */
static const double y_range[NY][2] = NMPC_Y_RANGE;
typedef char y_range_matches_the_outputs[NMPC_Y_RANGE_COUNT == NY ? 1 : -1];

typedef NMPC(real) real_t;

typedef struct {
    unsigned long long id;
    int reset;
    real_t x[NX], y_prev[NY], u_prev[NU];
    real_t y_ref[NREF][NY];
} job_t;

typedef struct {
    unsigned long long id;
    real_t u[NH][NU];
    int status, sqp_iterations, qp_iterations;
    double solve_s;
} result_t;

struct rt_server {
    rt_options opt;
    nmpc_layout layout;
    rt_counters c;

    /* main thread */
    NMPC(model) obs;
    double plan[NH][NU]; /* last plan sent (solver's or fallback), for the deadline fallback */
    int have_plan;
    double u_lo[NU], u_hi[NU];
    double y_lo[NY], y_hi[NY], y_step[NY]; /* plausibility limits and the largest step per cycle (0: none) */
    int have_session;
    uint32_t session, last_seq;
    double t_last_accept; /* arrival of the last accepted request */
    uint32_t retired[RETIRED_SESSIONS];
    unsigned long long n_retired; /* sessions retired so far; the ring index is n_retired % RETIRED_SESSIONS */
    struct in_addr ecu_addr;
    int ecu_any;
    int have_key;
    rt_key key;
    /* the accepted request's data; rx_* hold a datagram's data until it passes every check */
    double y_meas[NY], u_applied[NU], y_ref[NREF * NY], u_out[NU];
    double rx_y[NY], rx_u[NU], rx_ref[NREF * NY];
    int have_y_last; /* y_meas is the last accepted measurement (for the step check) */

    /* shared, under mu */
    pthread_mutex_t mu;
    pthread_cond_t cv_job, cv_done;
    pthread_t thread;
    int thread_started, quit, job_pending, busy, solver_reset_needed;
    unsigned long long next_job_id, result_id;
    job_t job;
    result_t result;
    double prepare_max_s;

    /* solver thread */
    job_t wjob;
    NMPC(solver) solver;
};

double rt_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

const char *rt_server_spec_name(void) { return NMPC_SPEC_NAME; }
const char *rt_server_spec_hash(void) { return NMPC_UP(SPEC_HASH); }
const nmpc_layout *rt_server_layout(const rt_server *s) { return &s->layout; }
const rt_counters *rt_server_counters(const rt_server *s) { return &s->c; }

const char *rt_drop_reason_name(int r)
{
    static const char *const names[RT_DROP_COUNT] = {"short",   "magic", "version", "format",  "long",
                                                     "length",  "crc",   "hash",    "nonfinite", "range",
                                                     "foreign", "stale", "session", "auth",    "implausible"};
    return r >= 0 && r < RT_DROP_COUNT ? names[r] : "unknown";
}

static void apply_solver_options(rt_server *s)
{
    if (s->opt.mode == RT_MODE_SQP)
        s->solver.opt.rti = 0;
    else if (s->opt.mode == RT_MODE_RTI)
        s->solver.opt.rti = 1;
    if (s->opt.max_iterations > 0)
        s->solver.opt.max_sqp_iterations = s->opt.max_iterations;
    if (s->opt.qp_max_iterations > 0)
        s->solver.opt.qp_max_iterations = s->opt.qp_max_iterations;
}

static int is_failure(int status)
{
    return status == NMPC_UP(NAN_DETECTED) || status == NMPC_UP(QP_FAILURE) || status == NMPC_UP(INFEASIBLE);
}

/* ---- solver thread ---- */

static void run_job(rt_server *s, const job_t *j, result_t *r)
{
    const NMPC(stats) * st;
    double t0;
    int i;
    if (j->reset) {
        NMPC(solver_init)(&s->solver);
        apply_solver_options(s);
    }
    NMPC(solver_set_initial_state)(&s->solver, j->x, j->y_prev, j->u_prev);
    for (i = 0; i < NREF; ++i)
        NMPC(solver_set_reference)(&s->solver, i, j->y_ref[i]);
    t0 = rt_now();
    r->status = s->solver.opt.rti ? NMPC(solver_feedback)(&s->solver) : NMPC(solver_solve)(&s->solver);
    r->solve_s = rt_now() - t0;
    NMPC(solver_get_plan)(&s->solver, r->u, NULL, NULL);
    st = NMPC(solver_get_stats)(&s->solver);
    r->sqp_iterations = st->sqp_iterations;
    r->qp_iterations = st->qp_iterations;
    r->id = j->id;
}

static void *solver_thread(void *arg)
{
    rt_server *s = (rt_server *)arg;
    result_t r;
    pthread_mutex_lock(&s->mu);
    for (;;) {
        while (!s->quit && !s->job_pending)
            pthread_cond_wait(&s->cv_job, &s->mu);
        if (s->quit)
            break;
        s->wjob = s->job;
        s->job_pending = 0;
        s->busy = 1;
        pthread_mutex_unlock(&s->mu);

        run_job(s, &s->wjob, &r);

        pthread_mutex_lock(&s->mu);
        s->result = r;
        s->result_id = r.id;
        pthread_cond_broadcast(&s->cv_done);
        if (s->solver.opt.rti) { /* RTI: the preparation phase runs after the reply, before the next cycle */
            double t0, dt;
            pthread_mutex_unlock(&s->mu);
            t0 = rt_now();
            NMPC(solver_prepare)(&s->solver);
            dt = rt_now() - t0;
            pthread_mutex_lock(&s->mu);
            if (dt > s->prepare_max_s)
                s->prepare_max_s = dt;
        }
        s->busy = 0;
        pthread_cond_broadcast(&s->cv_done);
    }
    pthread_mutex_unlock(&s->mu);
    return NULL;
}

/* ---- create / destroy ---- */

rt_server *rt_server_create(const rt_options *o, char *err, size_t n)
{
    rt_server *s;
    pthread_condattr_t ca;
    int j;
    s = (rt_server *)calloc(1, sizeof *s);
    if (!s) {
        snprintf(err, n, "out of memory");
        return NULL;
    }
    s->opt = *o;
    s->layout.ny = NY;
    s->layout.nu = NU;
    s->layout.n_ref = NREF;
    if (nmpc_parse_hash(NMPC_UP(SPEC_HASH), &s->layout.spec_hash) != 0) {
        snprintf(err, n, "the generated spec hash '%s' is not 16 hex digits", NMPC_UP(SPEC_HASH));
        free(s);
        return NULL;
    }
    if (nmpc_request_size(&s->layout, NMPC_FMT_F64) > NMPC_PROTO_MAX_DATAGRAM) {
        snprintf(err, n, "the network's request (%u bytes) exceeds one datagram of %u bytes",
                 (unsigned)nmpc_request_size(&s->layout, NMPC_FMT_F64), NMPC_PROTO_MAX_DATAGRAM);
        free(s);
        return NULL;
    }
    s->ecu_any = !strcmp(o->ecu_addr, "any");
    if (s->ecu_any)
        s->opt.ecu_port = -1;
    if (!s->ecu_any && inet_pton(AF_INET, o->ecu_addr, &s->ecu_addr) != 1) {
        snprintf(err, n, "ecu: '%s' is not an IPv4 address", o->ecu_addr);
        free(s);
        return NULL;
    }
    if (o->key_path[0]) {
        if (rt_key_load(&s->key, o->key_path, err, n) != 0) {
            free(s);
            return NULL;
        }
        s->have_key = 1;
        if (nmpc_request_size(&s->layout, NMPC_FMT_F64) + NMPC_PROTO_TAG_SIZE > NMPC_PROTO_MAX_DATAGRAM) {
            snprintf(err, n, "key: the network's request with its tag exceeds one datagram of %u bytes",
                     NMPC_PROTO_MAX_DATAGRAM);
            free(s);
            return NULL;
        }
    }
    NMPC(solver_init)(&s->solver);
    apply_solver_options(s);
    for (j = 0; j < NU; ++j) { /* the first NU rows are the inputs' hardware bounds (docs/formulation.md) */
        s->u_lo[j] = (double)s->solver.g_lower[j];
        s->u_hi[j] = (double)s->solver.g_upper[j];
    }
    for (j = 0; j < NY; ++j) { /* the spec's output ranges (nmpc_binding.h), widened by the margin */
        const double span = y_range[j][1] - y_range[j][0];
        if (span > 0) {
            s->y_lo[j] = y_range[j][0] - o->plausibility_margin * span;
            s->y_hi[j] = y_range[j][1] + o->plausibility_margin * span;
            s->y_step[j] = o->max_step * span;
        } else { /* no range in the spec: only --max-abs applies */
            s->y_lo[j] = -o->max_abs;
            s->y_hi[j] = o->max_abs;
            s->y_step[j] = 0;
        }
    }
    NMPC(model_init)(&s->obs);
    s->solver_reset_needed = 1;
    pthread_mutex_init(&s->mu, NULL);
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&s->cv_done, &ca);
    pthread_condattr_destroy(&ca);
    pthread_cond_init(&s->cv_job, NULL);
    if (pthread_create(&s->thread, NULL, solver_thread, s) != 0) {
        snprintf(err, n, "cannot start the solver thread");
        free(s);
        return NULL;
    }
    s->thread_started = 1;
    return s;
}

void rt_server_destroy(rt_server *s)
{
    if (!s)
        return;
    if (s->thread_started) {
        pthread_mutex_lock(&s->mu);
        s->quit = 1;
        pthread_cond_broadcast(&s->cv_job);
        pthread_mutex_unlock(&s->mu);
        pthread_join(s->thread, NULL);
    }
    pthread_cond_destroy(&s->cv_job);
    pthread_cond_destroy(&s->cv_done);
    pthread_mutex_destroy(&s->mu);
    free(s);
}

/* ---- checks ---- */

static int source_allowed(const rt_server *s, const struct sockaddr *src, socklen_t len)
{
    const struct sockaddr_in *in;
    if (s->ecu_any)
        return 1;
    if (!src || len < (socklen_t)sizeof(struct sockaddr_in) || src->sa_family != AF_INET)
        return 0;
    in = (const struct sockaddr_in *)(const void *)src;
    if (in->sin_addr.s_addr != s->ecu_addr.s_addr)
        return 0;
    return s->opt.ecu_port < 0 || ntohs(in->sin_port) == (unsigned)s->opt.ecu_port;
}

/* --max-abs on every received value and the hardware bounds on u_applied (the datagram's rx_* data) */
static int values_in_range(const rt_server *s)
{
    int i;
    const double m = s->opt.max_abs;
    for (i = 0; i < NY; ++i)
        if (fabs(s->rx_y[i]) > m)
            return 0;
    for (i = 0; i < NREF * NY; ++i)
        if (fabs(s->rx_ref[i]) > m)
            return 0;
    for (i = 0; i < NU; ++i) {
        double scale = fabs(s->u_lo[i]) > fabs(s->u_hi[i]) ? fabs(s->u_lo[i]) : fabs(s->u_hi[i]);
        double tol = s->opt.input_tolerance * (scale > 1 ? scale : 1);
        if (fabs(s->rx_u[i]) > m || s->rx_u[i] < s->u_lo[i] - tol || s->rx_u[i] > s->u_hi[i] + tol)
            return 0;
    }
    return 1;
}

/* Plausibility limits on y_meas and y_ref; the step limit on y_meas against the last accepted
 * measurement of the same session (not across a new session or a RESET, which start afresh). */
static int values_plausible(const rt_server *s, const nmpc_header *h)
{
    int i;
    const int step = s->have_y_last && s->have_session && h->session == s->session && !(h->flags & NMPC_REQ_RESET);
    for (i = 0; i < NY; ++i) {
        if (s->rx_y[i] < s->y_lo[i] || s->rx_y[i] > s->y_hi[i])
            return 0;
        if (step && s->y_step[i] > 0 && fabs(s->rx_y[i] - s->y_meas[i]) > s->y_step[i])
            return 0;
    }
    for (i = 0; i < NREF * NY; ++i)
        if (s->rx_ref[i] < s->y_lo[i % NY] || s->rx_ref[i] > s->y_hi[i % NY])
            return 0;
    return 1;
}

static int session_retired(const rt_server *s, uint32_t session)
{
    const unsigned used = s->n_retired < RETIRED_SESSIONS ? (unsigned)s->n_retired : RETIRED_SESSIONS;
    unsigned i;
    for (i = 0; i < used; ++i)
        if (s->retired[i] == session)
            return 1;
    return 0;
}

/* Sequence and session rule (docs/protocol.md). Returns -1 to accept, else a drop reason; *restart: the
 * datagram starts a session (the first after the runtime started, or a new one with RESTART). A new
 * session replaces the current one only with proof: a valid MAC (with a key every accepted datagram has
 * one), the pinned ECU port (the source was checked), or a current session idle for the timeout. */
static int check_sequence(const rt_server *s, const nmpc_header *h, double t_rx, int *restart)
{
    *restart = 0;
    if (!s->have_session) {
        *restart = 1;
        return -1;
    }
    if (h->session == s->session) {
        const uint32_t ahead = h->seq - s->last_seq; /* mod 2^32 */
        return ahead >= 1u && ahead <= RT_SEQ_WINDOW ? -1 : RT_DROP_STALE;
    }
    if (!(h->flags & NMPC_REQ_RESTART) || session_retired(s, h->session))
        return RT_DROP_SESSION;
    if (s->have_key || s->opt.ecu_port >= 0 || t_rx - s->t_last_accept >= 1e-3 * s->opt.session_timeout_ms) {
        *restart = 1;
        return -1;
    }
    return RT_DROP_SESSION;
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : v > hi ? hi : v; }

static void reset_controller(rt_server *s)
{
    NMPC(model_init)(&s->obs);
    s->have_plan = 0;
    pthread_mutex_lock(&s->mu);
    s->solver_reset_needed = 1;
    pthread_mutex_unlock(&s->mu);
}

/* Safe fallback: the previous plan shifted by one stage (last stage repeated), clamped to the hardware
 * bounds; without a plan, hold the applied input. */
static void fallback_control(rt_server *s)
{
    int i, j;
    if (s->have_plan) {
        for (i = 0; i + 1 < NH; ++i)
            for (j = 0; j < NU; ++j)
                s->plan[i][j] = s->plan[i + 1][j];
    } else {
        for (i = 0; i < NH; ++i)
            for (j = 0; j < NU; ++j)
                s->plan[i][j] = s->u_applied[j];
        s->have_plan = 1;
    }
    for (i = 0; i < NH; ++i)
        for (j = 0; j < NU; ++j)
            s->plan[i][j] = clampd(s->plan[i][j], s->u_lo[j], s->u_hi[j]);
    for (j = 0; j < NU; ++j)
        s->u_out[j] = s->plan[0][j];
}

static uint16_t sat16(int v) { return (uint16_t)(v < 0 ? 0 : v > 65535 ? 65535 : v); }
static uint32_t us32(double sec)
{
    double us = sec * 1e6;
    return (uint32_t)(us < 0 ? 0 : us > 4.0e9 ? 4.0e9 : us + 0.5);
}

static void to_timespec(double t, struct timespec *ts)
{
    ts->tv_sec = (time_t)t;
    ts->tv_nsec = (long)((t - (double)ts->tv_sec) * 1e9);
    if (ts->tv_nsec >= 1000000000L) {
        ts->tv_sec += 1;
        ts->tv_nsec -= 1000000000L;
    }
}

static size_t drop(rt_server *s, int reason, rt_cycle_record *rec)
{
    s->c.dropped++;
    s->c.drop[reason]++;
    if (rec)
        rec->drop_reason = reason;
    return 0;
}

/* ---- one datagram ---- */

size_t rt_server_handle(rt_server *s, const uint8_t *buf, size_t len, const struct sockaddr *src,
                        socklen_t srclen, double t_rx, uint8_t *out, size_t cap, rt_cycle_record *rec)
{
    nmpc_header h, rh;
    nmpc_reply_stats st;
    int r, restart, i, j, status = -1, sqp = 0, qp = 0, stale;
    unsigned flags = 0;
    double solve_s = 0;
    size_t n;
    const double t_pick = rt_now();
    const double queue_s = t_pick > t_rx ? t_pick - t_rx : 0;

    s->c.rx++;
    if (rec) {
        memset(rec, 0, sizeof *rec);
        rec->t_rx = t_rx;
        rec->status = -1;
        rec->drop_reason = -1;
        rec->nu = NU;
        rec->u = s->u_out;
    }
    if (rec)
        rec->queue_s = queue_s;
    /* every check first: nothing below changes state until the datagram is accepted */
    if (!source_allowed(s, src, srclen))
        return drop(s, RT_DROP_FOREIGN, rec);
    if (s->have_key) {
        len = nmpc_tag_check(buf, len, rt_key_mac, &s->key);
        if (len == 0)
            return drop(s, RT_DROP_AUTH, rec);
    }
    r = nmpc_unpack_request(&s->layout, buf, len, &h, s->rx_y, s->rx_u, s->rx_ref);
    if (r != NMPC_OK)
        return drop(s, r >= NMPC_E_SHORT && r <= NMPC_E_NONFINITE ? r - 1 : RT_DROP_FORMAT, rec);
    if (rec) {
        rec->session = h.session;
        rec->seq = h.seq;
        rec->cycle = h.cycle;
        rec->req_flags = h.flags;
    }
    if (s->opt.payload != RT_PAYLOAD_AUTO && h.format != (unsigned)s->opt.payload)
        return drop(s, RT_DROP_FORMAT, rec);
    if (!values_in_range(s))
        return drop(s, RT_DROP_RANGE, rec);
    if (!values_plausible(s, &h))
        return drop(s, RT_DROP_IMPLAUSIBLE, rec);
    r = check_sequence(s, &h, t_rx, &restart);
    if (r >= 0)
        return drop(s, r, rec);

    /* accepted */
    s->c.accepted++;
    if (rec)
        rec->accepted = 1;
    memcpy(s->y_meas, s->rx_y, sizeof s->y_meas);
    memcpy(s->u_applied, s->rx_u, sizeof s->u_applied);
    memcpy(s->y_ref, s->rx_ref, sizeof s->y_ref);
    s->have_y_last = 1;
    if (!restart && h.seq - s->last_seq > 1u)
        s->c.seq_gaps += h.seq - s->last_seq - 1u;
    if (restart && s->have_session) {
        s->retired[(unsigned)(s->n_retired % RETIRED_SESSIONS)] = s->session;
        s->n_retired++;
    }
    s->have_session = 1;
    s->session = h.session;
    s->last_seq = h.seq;
    s->t_last_accept = t_rx;
    if (queue_s > s->c.queue_max_s)
        s->c.queue_max_s = queue_s;
    if (restart || (h.flags & NMPC_REQ_RESET)) {
        reset_controller(s);
        flags |= NMPC_REP_RESTARTED;
        if (restart)
            s->c.restarts++;
        else
            s->c.resets++;
    }

    stale = queue_s >= 1e-3 * s->opt.deadline_ms;

    /* observer: every accepted cycle */
    {
        real_t ua[NU], ym[NY];
        for (j = 0; j < NU; ++j)
            ua[j] = (real_t)s->u_applied[j];
        for (j = 0; j < NY; ++j)
            ym[j] = (real_t)s->y_meas[j];
        NMPC(model_observe)(&s->obs, ua, ym, NULL);
    }

    if (stale) { /* waited in the queue past its deadline: answered at once, without a solve */
        flags |= NMPC_REP_STALE;
        s->c.stale_requests++;
    }
    if (!(h.flags & NMPC_REQ_ENABLE)) {
        flags |= NMPC_REP_DISABLED;
        s->c.disabled++;
        for (j = 0; j < NU; ++j)
            s->u_out[j] = clampd(s->u_applied[j], s->u_lo[j], s->u_hi[j]);
        s->have_plan = 0;
        pthread_mutex_lock(&s->mu);
        s->solver_reset_needed = 1;
        pthread_mutex_unlock(&s->mu);
    } else if (stale) {
        fallback_control(s);
        flags |= NMPC_REP_FALLBACK | NMPC_REP_DEADLINE;
        s->c.deadline_misses++;
        s->c.fallbacks++;
    } else {
        job_t *jb;
        unsigned long long id;
        struct timespec deadline;
        int got = 0, cancelled = 0, reset;
        result_t res;
        to_timespec(t_rx + 1e-3 * s->opt.deadline_ms, &deadline);
        pthread_mutex_lock(&s->mu);
        jb = &s->job;
        id = jb->id = ++s->next_job_id;
        reset = jb->reset = s->solver_reset_needed;
        s->solver_reset_needed = 0;
        for (j = 0; j < NX; ++j)
            jb->x[j] = s->obs.x[j];
        for (j = 0; j < NY; ++j)
            jb->y_prev[j] = s->obs.y_prev[j];
        for (j = 0; j < NU; ++j)
            jb->u_prev[j] = (real_t)s->u_applied[j];
        for (i = 0; i < NREF; ++i)
            for (j = 0; j < NY; ++j)
                jb->y_ref[i][j] = (real_t)s->y_ref[i * NY + j];
        s->job_pending = 1;
        pthread_cond_signal(&s->cv_job);
        while (s->result_id != id)
            if (pthread_cond_timedwait(&s->cv_done, &s->mu, &deadline) == ETIMEDOUT)
                break;
        /* a result counts only if it is there by the deadline (this thread may have been descheduled) */
        if (s->result_id == id && rt_now() <= t_rx + 1e-3 * s->opt.deadline_ms) {
            got = 1;
            res = s->result;
        } else if (s->job_pending) { /* still queued behind a late solve: withdraw it */
            s->job_pending = 0;
            cancelled = 1;
            if (reset)
                s->solver_reset_needed = 1;
        }
        pthread_mutex_unlock(&s->mu);

        if (got) {
            int finite = 1;
            status = res.status;
            sqp = res.sqp_iterations;
            qp = res.qp_iterations;
            solve_s = res.solve_s;
            s->c.solves++;
            s->c.solve_sum_s += solve_s;
            if (solve_s > s->c.solve_max_s)
                s->c.solve_max_s = solve_s;
            for (i = 0; i < NH; ++i)
                for (j = 0; j < NU; ++j) {
                    s->plan[i][j] = (double)res.u[i][j];
                    if (!isfinite(s->plan[i][j]))
                        finite = 0;
                }
            if (!finite) { /* cannot happen with a correct solver; never send a non-finite value */
                s->have_plan = 0;
                fallback_control(s);
                flags |= NMPC_REP_FALLBACK | NMPC_REP_SOLVER_FAIL;
                s->c.solver_failures++;
                s->c.fallbacks++;
            } else {
                s->have_plan = 1;
                for (j = 0; j < NU; ++j)
                    s->u_out[j] = clampd(s->plan[0][j], s->u_lo[j], s->u_hi[j]);
                if (is_failure(status)) {
                    flags |= NMPC_REP_FALLBACK | NMPC_REP_SOLVER_FAIL;
                    s->c.solver_failures++;
                    s->c.fallbacks++;
                }
            }
        } else {
            fallback_control(s);
            flags |= NMPC_REP_FALLBACK | NMPC_REP_DEADLINE | (cancelled ? NMPC_REP_BUSY : 0u);
            s->c.deadline_misses++;
            s->c.fallbacks++;
            if (cancelled)
                s->c.busy++;
            solve_s = rt_now() - t_rx;
        }
    }

    memset(&rh, 0, sizeof rh);
    rh.format = h.format;
    rh.session = h.session;
    rh.seq = h.seq;
    rh.cycle = h.cycle;
    rh.flags = (uint16_t)flags;
    st.solver_status = (int16_t)status;
    st.sqp_iterations = sat16(sqp);
    st.qp_iterations = sat16(qp);
    st.solve_time_us = us32(solve_s);
    st.dropped_total = (uint32_t)(s->c.dropped + s->c.kernel_drops);
    {
        const double t_tx = rt_now();
        st.turnaround_us = us32(t_tx - t_rx);
        if (t_tx - t_rx > s->c.turnaround_max_s)
            s->c.turnaround_max_s = t_tx - t_rx;
        if (rec)
            rec->turnaround_s = t_tx - t_rx;
    }
    n = nmpc_pack_reply(&s->layout, &rh, s->u_out, &st, out, cap);
    if (n && s->have_key)
        n = nmpc_tag_append(out, n, cap, rt_key_mac, &s->key);
    if (n)
        s->c.replies++;
    if (rec) {
        rec->rep_flags = flags;
        rec->status = status;
        rec->sqp_iterations = sqp;
        rec->qp_iterations = qp;
        rec->solve_s = solve_s;
    }
    return n;
}

void rt_server_set_deadline(rt_server *s, double deadline_ms) { s->opt.deadline_ms = deadline_ms; }
void rt_server_set_kernel_drops(rt_server *s, unsigned long long n) { s->c.kernel_drops = n; }
void rt_server_input_bounds(const rt_server *s, double *lo, double *hi)
{
    memcpy(lo, s->u_lo, sizeof s->u_lo);
    memcpy(hi, s->u_hi, sizeof s->u_hi);
}

void rt_server_output_limits(const rt_server *s, double *lo, double *hi)
{
    memcpy(lo, s->y_lo, sizeof s->y_lo);
    memcpy(hi, s->y_hi, sizeof s->y_hi);
}

void rt_server_test_set_retired_count(rt_server *s, unsigned long long n) { s->n_retired = n; }

int rt_server_fallback_plan(const rt_server *s, double *plan, int max_stages)
{
    int i, j;
    if (!s->have_plan)
        return 0;
    for (i = 0; i < NH && i < max_stages; ++i)
        for (j = 0; j < NU; ++j)
            plan[i * NU + j] = s->plan[i][j];
    return i;
}

/* ---- reporting ---- */

void rt_server_format_stats(const rt_server *s, char *buf, size_t n)
{
    const rt_counters *c = &s->c;
    size_t off;
    int i;
    double prep;
    pthread_mutex_lock((pthread_mutex_t *)&s->mu);
    prep = s->prepare_max_s;
    pthread_mutex_unlock((pthread_mutex_t *)&s->mu);
    off = (size_t)snprintf(buf, n, "rx=%llu accepted=%llu replies=%llu dropped=%llu", c->rx, c->accepted,
                           c->replies, c->dropped);
    for (i = 0; i < RT_DROP_COUNT && off < n; ++i)
        off += (size_t)snprintf(buf + off, n - off, " drop_%s=%llu", rt_drop_reason_name(i), c->drop[i]);
    if (off < n)
        snprintf(buf + off, n - off,
                 " kernel_drops=%llu fallbacks=%llu deadline_misses=%llu stale_requests=%llu solver_failures=%llu"
                 " busy=%llu restarts=%llu resets=%llu disabled=%llu seq_gaps=%llu solves=%llu solve_us_mean=%.1f"
                 " solve_us_max=%.1f turnaround_us_max=%.1f queue_us_max=%.1f prepare_us_max=%.1f",
                 c->kernel_drops, c->fallbacks, c->deadline_misses, c->stale_requests, c->solver_failures, c->busy,
                 c->restarts, c->resets, c->disabled, c->seq_gaps, c->solves,
                 c->solves ? 1e6 * c->solve_sum_s / (double)c->solves : 0.0, 1e6 * c->solve_max_s,
                 1e6 * c->turnaround_max_s, 1e6 * c->queue_max_s, 1e6 * prep);
}

void rt_server_log_header(const rt_server *s, char *buf, size_t n)
{
    size_t off;
    int j;
    (void)s;
    off = (size_t)snprintf(buf, n, "t_rx_s,accepted,drop_reason,session,seq,cycle,req_flags,rep_flags,status,"
                                   "sqp_iterations,qp_iterations,solve_us,turnaround_us,queue_us");
    for (j = 0; j < NU && off < n; ++j)
        off += (size_t)snprintf(buf + off, n - off, ",u%d", j);
}

void rt_server_format_record(const rt_cycle_record *r, char *buf, size_t n)
{
    size_t off;
    int j;
    off = (size_t)snprintf(buf, n, "%.6f,%d,%s,%lu,%lu,%lu,%u,%u,%d,%d,%d,%.1f,%.1f,%.1f", r->t_rx, r->accepted,
                           r->accepted ? "" : rt_drop_reason_name(r->drop_reason), (unsigned long)r->session,
                           (unsigned long)r->seq, (unsigned long)r->cycle, r->req_flags, r->rep_flags, r->status,
                           r->sqp_iterations, r->qp_iterations, 1e6 * r->solve_s, 1e6 * r->turnaround_s,
                           1e6 * r->queue_s);
    for (j = 0; j < r->nu && off < n; ++j)
        off += (size_t)snprintf(buf + off, n - off, ",%.17g", r->accepted ? r->u[j] : 0.0);
}
