/* nmpc_sqp.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * Gauss-Newton SQP and real-time iteration for the Delta-u-augmented OCP of docs/formulation.md, and the
 * solver API of nmpc_solver.h. Reading order: stage evaluation (model + augmented Jacobians) -> QP
 * assembly -> merit function and line search -> SQP / RTI drivers -> API.
 *
 * Compiled through a generated <name>_solver.c, which includes <name>_solver.h and nmpc_names.h and
 * then defines, before it includes this file, the spec's tables:
 *   v_kind[NV], v_index[NV]   where each network input comes from: 0 = input u[index], 1 = fed-back yf[index]
 *   fb_output[NF + 1]         output index of each fed-back entry (one spare entry -1)
 *   s_y[NY], s_u[NU]          output and input scaling (docs/formulation.md, "Normalisation")
 *   row_kind[NG] (NMPC_ROW_*), row_index[NG], row_has_lower[NG], row_has_upper[NG], row_soft[NG]
 *   default_y_ref[N + 1][NY], default_u_ref[NU], default_w_y[NY], default_w_u[NU], default_w_du[NU],
 *   default_g_lower[NG], default_g_upper[NG], default_zl[NG], default_zu[NG], default_Zl[NG], default_Zu[NG]
 * and the default options NMPC_DEFAULT_<OPTION> (the fields of nmpc_options, upper case, and
 * NMPC_DEFAULT_TERMINAL_WEIGHT). Phase timers: NMPC_CLOCK_SECONDS() (any monotonic clock returning
 * seconds as a double) or NMPC_POSIX_CLOCK (clock_gettime, with _POSIX_C_SOURCE defined before any
 * system header); without either, all times are 0 and no timer code is compiled (NMPC_TIMED), so a float
 * build has no double arithmetic.
 */
#include <stddef.h>

#include "nmpc_qp_internal.h"

#if !defined(NMPC_N) || !defined(NMPC_DEFAULT_MAX_SQP_ITERATIONS)
#error "nmpc_sqp.c is compiled through an instantiation (<name>_solver.c), which defines the sizes, names and tables"
#endif

#if !defined(NMPC_CLOCK_SECONDS) && defined(NMPC_POSIX_CLOCK)
#include <time.h>
static double clock_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#define NMPC_CLOCK_SECONDS() clock_seconds()
#endif
#ifdef NMPC_CLOCK_SECONDS
#define NMPC_HAVE_CLOCK 1
#define NMPC_TIMED(...) __VA_ARGS__
#else
#define NMPC_HAVE_CLOCK 0
#define NMPC_TIMED(...) /* no clock: the times stay at reset_stats' 0 */
#endif

#define NMPC_IU (NMPC_NX + NMPC_NF) /* offset of up in z */

/* Levenberg-Marquardt damping after a failed line search, in units of the largest curvature of the
 * QP's Hessian in du (docs/formulation.md, "Globalisation"): the first damped QP adds 0.1 of it to the
 * du diagonal, each further failure 100 times more; past NMPC_DAMPING_MAX the iterate is converged */
#define NMPC_DAMPING_START ((nmpc_real)1 / 10)
#define NMPC_DAMPING_MAX ((nmpc_real)1e5)

/* unit roundoff of nmpc_real: the line search's limit of resolution is 1000 of it, relative to phi */
static const nmpc_real real_epsilon = sizeof(nmpc_real) == sizeof(float) ? (nmpc_real)1.1920929e-7 : (nmpc_real)2.220446049250313e-16;

static int is_finite(nmpc_real x)
{
    return x == x && x - x == 0; /* false for NaN and +-inf, without isfinite (C99 macro on real floating types) */
}

/* the time-bounded mode's clock in microseconds: the caller's, else the build's (nmpc_options.deadline_us) */
static long long now_us(const nmpc_solver *s)
{
    if (s->opt.clock_us != NULL)
        return (long long)s->opt.clock_us(s->opt.clock_context);
#ifdef NMPC_CLOCK_SECONDS
    return (long long)(NMPC_CLOCK_SECONDS() * 1e6);
#else
    return 0;
#endif
}

static nmpc_real clamp_to(nmpc_real x, nmpc_real lo, nmpc_real hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* ---- stage evaluation ----
 * z_next = F(z, du), y = outputs of the stage. With Jacobians (Fz != NULL) also
 *   Fz = dz_next/dz, Fu = dz_next/ddu, Yz = dy/dz, Yu = dy/ddu  (docs/formulation.md), through the model's
 * Jacobian cache when cache != NULL; with if_cached only where the cache has them (model_step_jac_if_cached).
 * Returns 0 where Jacobians were asked for and not computed (Fz..Yu untouched), else 1. */
static int stage_eval(nmpc_jac_cache *cache, const nmpc_real z[NMPC_NZ], const nmpc_real du[NMPC_NU],
                               nmpc_real z_next[NMPC_NZ], nmpc_real y[NMPC_NY],
                               nmpc_real Fz[NMPC_NZ][NMPC_NZ], nmpc_real Fu[NMPC_NZ][NMPC_NU],
                               nmpc_real Yz[NMPC_NY][NMPC_NZ], nmpc_real Yu[NMPC_NY][NMPC_NU], int if_cached)
{
    nmpc_real u[NMPC_NU], y_prev[NMPC_NY], v[NMPC_NV];
    int i, j, f, p, have_jac = 1;
    for (j = 0; j < NMPC_NU; ++j)
        u[j] = z[NMPC_IU + j] + du[j];
    for (i = 0; i < NMPC_NY; ++i)
        y_prev[i] = 0; /* outputs that are not fed back do not enter the network */
    for (f = 0; f < NMPC_NF; ++f)
        y_prev[fb_output[f]] = z[NMPC_NX + f];
    nmpc_model_network_input(u, y_prev, v);
    if (Fz == NULL) {
        nmpc_model_step(z, v, z_next, y);
    } else {
        nmpc_real Ax[NMPC_NX][NMPC_NX], Bv[NMPC_NX][NMPC_NV];
        nmpc_real Cy[NMPC_NY][NMPC_NX], Dy[NMPC_NY][NMPC_NV];
        if (if_cached)
            have_jac = nmpc_model_step_jac_if_cached(cache, z, v, z_next, y, Ax, Bv, Cy, Dy);
        else
            nmpc_model_step_jac_cached(cache, z, v, z_next, y, Ax, Bv, Cy, Dy);
        if (have_jac) {
            for (i = 0; i < NMPC_NZ; ++i) {
                for (j = 0; j < NMPC_NZ; ++j)
                    Fz[i][j] = 0;
                for (j = 0; j < NMPC_NU; ++j)
                    Fu[i][j] = 0;
            }
            /* rows of x+ and of y: [d/dx | d/dyf = (.)Pf | d/dup = (.)Pu], d/ddu = (.)Pu */
            for (i = 0; i < NMPC_NX; ++i)
                for (j = 0; j < NMPC_NX; ++j)
                    Fz[i][j] = Ax[i][j];
            for (i = 0; i < NMPC_NY; ++i) {
                for (j = 0; j < NMPC_NX; ++j)
                    Yz[i][j] = Cy[i][j];
                for (j = NMPC_NX; j < NMPC_NZ; ++j)
                    Yz[i][j] = 0;
                for (j = 0; j < NMPC_NU; ++j)
                    Yu[i][j] = 0;
            }
            for (p = 0; p < NMPC_NV; ++p) {
                const int col = v_kind[p] ? NMPC_NX + v_index[p] : NMPC_IU + v_index[p];
                for (i = 0; i < NMPC_NX; ++i) {
                    Fz[i][col] += Bv[i][p];
                    if (!v_kind[p])
                        Fu[i][v_index[p]] += Bv[i][p];
                }
                for (i = 0; i < NMPC_NY; ++i) {
                    Yz[i][col] += Dy[i][p];
                    if (!v_kind[p])
                        Yu[i][v_index[p]] += Dy[i][p];
                }
            }
            /* rows of yf+ = y[fb] and of up+ = u = up + du */
            for (f = 0; f < NMPC_NF; ++f) {
                for (j = 0; j < NMPC_NZ; ++j)
                    Fz[NMPC_NX + f][j] = Yz[fb_output[f]][j];
                for (j = 0; j < NMPC_NU; ++j)
                    Fu[NMPC_NX + f][j] = Yu[fb_output[f]][j];
            }
            for (j = 0; j < NMPC_NU; ++j) {
                Fz[NMPC_IU + j][NMPC_IU + j] = 1;
                Fu[NMPC_IU + j][j] = 1;
            }
        }
    }
    for (f = 0; f < NMPC_NF; ++f)
        z_next[NMPC_NX + f] = y[fb_output[f]];
    for (j = 0; j < NMPC_NU; ++j)
        z_next[NMPC_IU + j] = u[j];
    return have_jac;
}

/* sqrt(weight) / scale of every residual row (docs/formulation.md, "Cost"), from the weights of this solve:
 * computed once per solve (or preparation) instead of at every residual evaluation */
static void residual_weights(nmpc_solver *s)
{
    int o, j;
    for (o = 0; o < NMPC_NY; ++o) {
        s->work.wr_y[o] = NMPC_SQRT(s->w_y[o]) / s_y[o];
        s->work.wr_t[o] = NMPC_SQRT(s->terminal_weight * s->w_y[o]) / s_y[o];
        s->work.wl_y[o] = NMPC_SQRT(2 * s->w_y[o]) / s_y[o];
        s->work.wl_t[o] = NMPC_SQRT(2 * (s->terminal_weight * s->w_y[o])) / s_y[o];
    }
    for (j = 0; j < NMPC_NU; ++j) {
        s->work.wr_u[j] = NMPC_SQRT(s->w_u[j]) / s_u[j];
        s->work.wr_du[j] = NMPC_SQRT(s->w_du[j]) / s_u[j];
    }
}

/* least-squares residual rows of stage i (docs/formulation.md, "Cost"); their Jacobian is assembled in
 * build_qp */
static void residual(const nmpc_solver *s, int i, const nmpc_real z[NMPC_NZ],
                              const nmpc_real du[NMPC_NU], const nmpc_real y[NMPC_NY],
                              nmpc_real r[NMPC_NR])
{
    int o, j;
    for (o = 0; o < NMPC_NY; ++o)
        r[o] = s->work.wr_y[o] * (y[o] - s->y_ref[i][o]);
    for (j = 0; j < NMPC_NU; ++j) {
        r[NMPC_NY + j] = s->work.wr_u[j] * (z[NMPC_IU + j] + du[j] - s->u_ref[j]);
        r[NMPC_NY + NMPC_NU + j] = s->work.wr_du[j] * du[j];
    }
}

/* normalised row values of a stage */
static void rows(const nmpc_real z[NMPC_NZ], const nmpc_real du[NMPC_NU],
                          const nmpc_real y[NMPC_NY], nmpc_real row[NMPC_NG])
{
    int g;
    for (g = 0; g < NMPC_NG; ++g) {
        const int k = row_index[g];
        if (row_kind[g] == NMPC_ROW_INPUT)
            row[g] = (z[NMPC_IU + k] + du[k]) / s_u[k];
        else if (row_kind[g] == NMPC_ROW_RATE)
            row[g] = du[k] / s_u[k];
        else
            row[g] = y[k] / s_y[k];
    }
}

static nmpc_real row_scale(int g)
{
    return row_kind[g] == NMPC_ROW_OUTPUT ? s_y[row_index[g]] : s_u[row_index[g]];
}

/* the Jacobian cache the options ask for */
static nmpc_jac_cache *cache_of(nmpc_solver *s)
{
    return s->opt.jacobian_cache ? &s->work.jac_cache : NULL;
}

/* the output-disturbance estimate added to a stage's model outputs (nmpc_solver.y_dist) */
static void add_disturbance(const nmpc_solver *s, nmpc_real y[NMPC_NY])
{
    int o;
    for (o = 0; o < NMPC_NY; ++o)
        y[o] += s->y_dist[o];
}

/* ---- forward simulation and merit ---- */

/* z_1..z_N, y_0..y_{N-1} (and y_N for the terminal cost) from z_0 and du; row values too. With jac, also the
 * Jacobians of every stage at this trajectory, stored as the linearisation of the next QP: A_i, B_i in the
 * QP, Yz_i, Yu_i in the solver (build_qp assembles the rest from them). jac = NMPC_SIM_JAC_IF_CACHED takes
 * them only where the Jacobian cache has them and sets missing[i] (i = 0..N) where it has not: for a trial
 * that may be rejected (jacobians_of_missing() completes them if it is kept). Returns the stages missing. */
enum { NMPC_SIM_VALUES = 0, NMPC_SIM_JAC = 1, NMPC_SIM_JAC_IF_CACHED = 2 };
static int simulate(nmpc_solver *s, nmpc_real (*du)[NMPC_NU], nmpc_real (*z)[NMPC_NZ],
                             nmpc_real (*y)[NMPC_NY], nmpc_real (*row)[NMPC_NG], int jac,
                             unsigned char missing[NMPC_N + 1])
{
    const int if_cached = jac == NMPC_SIM_JAC_IF_CACHED;
    int i, n_missing = 0;
    for (i = 0; i < NMPC_N; ++i) {
        int got = 1;
        if (jac)
            got = stage_eval(cache_of(s), z[i], du[i], z[i + 1], y[i], s->work.qp.A[i], s->work.qp.B[i], s->work.Yz[i], s->work.Yu[i], if_cached);
        else
            stage_eval(NULL, z[i], du[i], z[i + 1], y[i], NULL, NULL, NULL, NULL, 0);
        add_disturbance(s, y[i]);
        rows(z[i], du[i], y[i], row[i]);
        if (if_cached)
            missing[i] = (unsigned char)!got;
        n_missing += !got;
    }
#if NMPC_HAS_TERMINAL
    {
        nmpc_real zero[NMPC_NU] = {0}, zt[NMPC_NZ];
        int got = 1;
        if (jac) {
            nmpc_real Fz[NMPC_NZ][NMPC_NZ], Fu[NMPC_NZ][NMPC_NU];
            got = stage_eval(cache_of(s), z[NMPC_N], zero, zt, y[NMPC_N], Fz, Fu, s->work.Yz[NMPC_N], s->work.Yu[NMPC_N], if_cached);
        } else {
            stage_eval(NULL, z[NMPC_N], zero, zt, y[NMPC_N], NULL, NULL, NULL, NULL, 0);
        }
        add_disturbance(s, y[NMPC_N]);
        if (if_cached)
            missing[NMPC_N] = (unsigned char)!got;
        n_missing += !got;
    }
#else
    if (if_cached)
        missing[NMPC_N] = 0;
#endif
    return n_missing;
}

/* a trial of the line search or of RTI's acceptance test becomes the iterate: its inputs, states,
 * outputs (y_N only with a terminal cost: simulate() sets it only then) and rows */
static void adopt_trial(nmpc_solver *s, nmpc_real (*du)[NMPC_NU], nmpc_real (*z)[NMPC_NZ],
                        nmpc_real (*y)[NMPC_NY], nmpc_real (*row)[NMPC_NG])
{
    int i, a, j, g;
    for (i = 0; i <= NMPC_N; ++i) {
        for (a = 0; a < NMPC_NZ; ++a)
            s->work.z[i][a] = z[i][a];
        for (j = 0; j < NMPC_NY && (i < NMPC_N || NMPC_HAS_TERMINAL); ++j)
            s->work.y[i][j] = y[i][j];
        if (i < NMPC_N) {
            for (j = 0; j < NMPC_NU; ++j)
                s->work.du[i][j] = du[i][j];
            for (g = 0; g < NMPC_NG; ++g)
                s->work.row[i][g] = row[i][g];
        }
    }
}

/* The Jacobians simulate(.., SIM_JAC_IF_CACHED, missing) left out, at the iterate (s->work.z, s->work.du) it was copied
 * to: the same numbers as a simulation with SIM_JAC (the stage values come out the same, and are not kept). */
static void jacobians_of_missing(nmpc_solver *s, const unsigned char missing[NMPC_N + 1])
{
    nmpc_real zn[NMPC_NZ], yy[NMPC_NY];
    int i;
    for (i = 0; i < NMPC_N; ++i)
        if (missing[i])
            stage_eval(cache_of(s), s->work.z[i], s->work.du[i], zn, yy, s->work.qp.A[i], s->work.qp.B[i], s->work.Yz[i], s->work.Yu[i], 0);
#if NMPC_HAS_TERMINAL
    if (missing[NMPC_N]) {
        nmpc_real zero[NMPC_NU] = {0}, Fz[NMPC_NZ][NMPC_NZ], Fu[NMPC_NZ][NMPC_NU];
        stage_eval(cache_of(s), s->work.z[NMPC_N], zero, zn, yy, Fz, Fu, s->work.Yz[NMPC_N], s->work.Yu[NMPC_N], 0);
    }
#endif
}

/* penalty of output row g at the margins cl = value - lower, cu = upper - value (normalised): soft rows
 * zl*sl + Zl*sl^2/2 (and upper alike) at the violation sl = max(0, -cl); hard rows mu * violation */
static nmpc_real row_penalty(const nmpc_solver *s, int g, nmpc_real cl, nmpc_real cu)
{
    nmpc_real p = 0;
    if (row_soft[g]) {
        if (row_has_lower[g] && cl < 0)
            p += s->zl[g] * -cl + s->Zl[g] * cl * cl / 2;
        if (row_has_upper[g] && cu < 0)
            p += s->zu[g] * -cu + s->Zu[g] * cu * cu / 2;
    } else {
        if (row_has_lower[g] && cl < 0)
            p += s->work.mu_merit * -cl;
        if (row_has_upper[g] && cu < 0)
            p += s->work.mu_merit * -cu;
    }
    return p;
}

/* phi = J + soft penalties + mu * hard output violations (docs/formulation.md, "Globalisation") */
/* (pointer parameters rather than [N][..] arrays: gcc's -Wstringop-overflow misreads the latter) */
static nmpc_real merit(const nmpc_solver *s, nmpc_real (*du)[NMPC_NU], nmpc_real (*z)[NMPC_NZ],
                                    nmpc_real (*y)[NMPC_NY], nmpc_real (*row)[NMPC_NG])
{
    nmpc_real phi = 0, r[NMPC_NR];
    int i, k, g;
    for (i = 0; i < NMPC_N; ++i) {
        residual(s, i, z[i], du[i], y[i], r);
        for (k = 0; k < NMPC_NR; ++k)
            phi += r[k] * r[k];
        for (g = 0; g < NMPC_NG; ++g) {
            const nmpc_real sc = row_scale(g);
            if (row_kind[g] != NMPC_ROW_OUTPUT)
                continue; /* input and rate rows are linear: they hold along the step */
            phi += row_penalty(s, g, row[i][g] - s->g_lower[g] / sc, s->g_upper[g] / sc - row[i][g]);
        }
    }
#if NMPC_HAS_TERMINAL
    for (k = 0; k < NMPC_NY; ++k) {
        const nmpc_real e = s->work.wr_t[k] * (y[NMPC_N][k] - s->y_ref[NMPC_N][k]);
        phi += e * e;
    }
#endif
    return phi;
}

/* largest violation of the hard rows (normalised) along the current iterate. Input and rate rows count
 * only beyond the rounding of the sums u_i = u_prev + du_0 + ... + du_i that form them (100 (N + 1) units
 * of rounding of the bound's size): finish() clamps the returned plan to them exactly, and in float that
 * rounding alone (1e-5 of a bound of size 1) is above a tol_constraint of 1e-6. */
static nmpc_real hard_violation(const nmpc_solver *s)
{
    int i, g;
    nmpc_real v = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (g = 0; g < NMPC_NG; ++g) {
            const nmpc_real sc = row_scale(g), lo = s->g_lower[g] / sc, hi = s->g_upper[g] / sc;
            nmpc_real vl = lo - s->work.row[i][g], vu = s->work.row[i][g] - hi;
            if (row_soft[g])
                continue;
            if (row_kind[g] != NMPC_ROW_OUTPUT) {
                const nmpc_real slack = 100 * (NMPC_N + 1) * real_epsilon;
                vl -= slack * (1 + NMPC_FABS(lo));
                vu -= slack * (1 + NMPC_FABS(hi));
            }
            if (row_has_lower[g] && vl > v)
                v = vl;
            if (row_has_upper[g] && vu > v)
                v = vu;
        }
    return v;
}

/* ---- linearisation and QP assembly at the current iterate (z, du) ---- */

/* Sequential simulation (merit_backtracking, and every first iterate): the states become the forward
 * simulation of du from z_0 with the Jacobians of every stage; the defects are zero. */
static void linearize_simulated(nmpc_solver *s)
{
    int i, a;
    simulate(s, s->work.du, s->work.z, s->work.y, s->work.row, NMPC_SIM_JAC, NULL);
    for (i = 0; i < NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a)
            s->work.qp.b[i][a] = 0;
}

/* fixed_step: every stage at its own (z_i, du_i); the defects b_i = F(z_i, du_i) - z_{i+1} enter the QP.
 * Returns the largest defect. */
static nmpc_real linearize_at_iterate(nmpc_solver *s)
{
    nmpc_real defect = 0, znext[NMPC_NZ];
    int i, a;
    for (i = 0; i < NMPC_N; ++i) {
        stage_eval(cache_of(s), s->work.z[i], s->work.du[i], znext, s->work.y[i], s->work.qp.A[i], s->work.qp.B[i], s->work.Yz[i], s->work.Yu[i], 0);
        add_disturbance(s, s->work.y[i]);
        rows(s->work.z[i], s->work.du[i], s->work.y[i], s->work.row[i]);
        for (a = 0; a < NMPC_NZ; ++a) {
            const nmpc_real d = znext[a] - s->work.z[i + 1][a];
            s->work.qp.b[i][a] = d;
            if ((d < 0 ? -d : d) > defect)
                defect = d < 0 ? -d : d;
        }
    }
#if NMPC_HAS_TERMINAL
    {
        nmpc_real Fz[NMPC_NZ][NMPC_NZ], Fu[NMPC_NZ][NMPC_NU], zero[NMPC_NU] = {0};
        stage_eval(cache_of(s), s->work.z[NMPC_N], zero, znext, s->work.y[NMPC_N], Fz, Fu, s->work.Yz[NMPC_N], s->work.Yu[NMPC_N], 0);
        add_disturbance(s, s->work.y[NMPC_N]);
    }
#endif
    return defect;
}

/* The QP from the linearisation (A_i, B_i, b_i in the QP; y, rows, Yz, Yu in the solver):
 * H_i = 2 J'J + rho I, g_i = 2 J'r with J = dr/d(z, du); rows linearised. No model evaluation here. */
static void build_qp(nmpc_solver *s)
{
    nmpc_qp *qp = &s->work.qp;
    int i, a, c, k, g;
    for (i = 0; i <= NMPC_N; ++i) {
        /* J = dr/d(z, du): its output rows are wr_y Yz, wr_y Yu (wr_t Yz at stage N); the input and rate
         * rows have one or two constant entries (sqrt(w)/scale at up_j and du_j) and go into the
         * Hessian's remainder (Qd, Sd, Rd) and q, r directly */
        nmpc_real *r = s->work.res[i];
        const int n = i < NMPC_N ? NMPC_NZ + NMPC_NU : NMPC_NZ;
        const int ny = i < NMPC_N || NMPC_HAS_TERMINAL ? NMPC_NY : 0; /* output rows of J */
        for (k = 0; k < NMPC_NR; ++k)
            r[k] = 0;
        if (i < NMPC_N) {
            residual(s, i, s->work.z[i], s->work.du[i], s->work.y[i], r);
            /* constraint rows */
            for (g = 0; g < NMPC_NG; ++g) {
                const int idx = row_index[g];
                const nmpc_real sc = row_scale(g);
                for (c = 0; c < NMPC_NZ; ++c)
                    qp->C[i][g][c] = 0;
                for (c = 0; c < NMPC_NU; ++c)
                    qp->D[i][g][c] = 0;
                if (row_kind[g] == NMPC_ROW_INPUT) {
                    qp->C[i][g][NMPC_IU + idx] = 1 / sc;
                    qp->D[i][g][idx] = 1 / sc;
                } else if (row_kind[g] == NMPC_ROW_RATE) {
                    qp->D[i][g][idx] = 1 / sc;
                } else {
                    for (c = 0; c < NMPC_NZ; ++c)
                        qp->C[i][g][c] = s->work.Yz[i][idx][c] / sc;
                    for (c = 0; c < NMPC_NU; ++c)
                        qp->D[i][g][c] = s->work.Yu[i][idx][c] / sc;
                }
                qp->lg[i][g] = s->g_lower[g] / sc - s->work.row[i][g];
                qp->ug[i][g] = s->g_upper[g] / sc - s->work.row[i][g];
                qp->has_lg[i][g] = row_has_lower[g];
                qp->has_ug[i][g] = row_has_upper[g];
                qp->soft[i][g] = row_soft[g];
                qp->zl[i][g] = s->zl[g];
                qp->zu[i][g] = s->zu[g];
                qp->Zl[i][g] = s->Zl[g];
                qp->Zu[i][g] = s->Zu[g];
            }
        }
#if NMPC_HAS_TERMINAL
        else {
            for (k = 0; k < NMPC_NY; ++k)
                r[k] = s->work.wr_t[k] * (s->work.y[i][k] - s->y_ref[i][k]);
        }
#endif
        /* Gauss-Newton Hessian H = 2 J'J + rho I as the QP's factor and remainder (nmpc_qp.h,
         * hessian_factor): the output rows L = sqrt(2) J_y, the remainder rho I plus the input and rate
         * rows' entries (below); H itself is never formed here. Gradient g = 2 J'r. Without a terminal
         * cost, stage N has no output rows (L = 0, r = 0): H = rho I, g = 0. */
        for (k = 0; k < NMPC_NY; ++k) {
            const nmpc_real wl = i < NMPC_N ? s->work.wl_y[k] : s->work.wl_t[k];
            for (c = 0; c < NMPC_NZ; ++c)
                qp->Lz[i][k][c] = i < NMPC_N || NMPC_HAS_TERMINAL ? wl * s->work.Yz[i][k][c] : (nmpc_real)0;
            for (c = 0; c < NMPC_NU && i < NMPC_N; ++c)
                qp->Lu[i][k][c] = wl * s->work.Yu[i][k][c];
        }
        for (a = 0; a < n; ++a) {
            nmpc_real gs = 0;
            for (k = 0; k < ny; ++k) {
                const nmpc_real wr = i < NMPC_N ? s->work.wr_y[k] : s->work.wr_t[k];
                const nmpc_real w = 2 * (wr * (a < NMPC_NZ ? s->work.Yz[i][k][a] : s->work.Yu[i][k][a - NMPC_NZ]));
                gs += w * r[k];
            }
            if (a < NMPC_NZ)
                qp->q[i][a] = gs;
            else
                qp->r[i][a - NMPC_NZ] = gs;
        }
        for (c = 0; c < NMPC_NZ; ++c)
            qp->Qd[i][c] = s->opt.regularization;
        for (a = 0; a < NMPC_NU && i < NMPC_N; ++a) {
            for (c = 0; c < NMPC_NZ; ++c)
                qp->Sd[i][a][c] = 0;
            for (c = 0; c < NMPC_NU; ++c)
                qp->Rd[i][a][c] = c == a ? s->opt.regularization : (nmpc_real)0;
        }
        /* the input and rate rows: u_k = up_k + du_k (one Sd entry: S is stored once, H has it twice) */
        if (i < NMPC_N)
            for (k = 0; k < NMPC_NU; ++k) {
                const int iz = NMPC_IU + k;
                const nmpc_real hu = 2 * s->work.wr_u[k] * s->work.wr_u[k], hd = 2 * s->work.wr_du[k] * s->work.wr_du[k];
                qp->Qd[i][iz] += hu;
                qp->Sd[i][k][iz] = hu;
                qp->Rd[i][k][k] += hu + hd;
                qp->q[i][iz] += 2 * s->work.wr_u[k] * r[NMPC_NY + k];
                qp->r[i][k] += 2 * s->work.wr_u[k] * r[NMPC_NY + k] + 2 * s->work.wr_du[k] * r[NMPC_NY + NMPC_NU + k];
            }
    }
    for (a = 0; a < NMPC_NZ; ++a)
        qp->dz0[a] = 0; /* the QP's dz_0: 0 at an SQP iterate (z_0 is the measurement); feedback() sets its own */
    qp->hessian_factor = 1;
    qp->max_iterations = s->opt.qp_max_iterations;
    qp->tolerance = s->opt.qp_tolerance;
    qp->complementarity_tolerance = s->opt.qp_complementarity_tolerance;
    qp->warm_start = 0; /* solve_qp_at_iterate decides */
    qp->skip_dynamics_multipliers = 1; /* the SQP reads du, dz and the row multipliers only */
}

/* Both products of the QP step d = (dz, du) with its Hessian, in one pass over H d:
 * returns ||H d||_inf over the free unknowns (not dz_0), the NLP's stationarity residual at the QP's
 * linearisation point (docs/formulation.md), and sets *model to the QP model of the least-squares
 * decrease g'd + 1/2 d'Hd (the line search's predicted reduction reads it) */
static nmpc_real step_products(const nmpc_qp *qp, nmpc_real *model)
{
    nmpc_real m = 0, dec = 0, hz[NMPC_NZ], hu[NMPC_NU];
    int i, a;
    for (i = 0; i <= NMPC_N; ++i) {
        nmpc_qp_hessian_times(qp, i, qp->dz[i], qp->du[i < NMPC_N ? i : 0], hz, hu); /* (du unused at N) */
        for (a = 0; a < NMPC_NZ; ++a) {
            const nmpc_real h = hz[a] < 0 ? -hz[a] : hz[a];
            dec += (qp->q[i][a] + hz[a] / 2) * qp->dz[i][a];
            m = i > 0 && h > m ? h : m;
        }
        for (a = 0; a < NMPC_NU && i < NMPC_N; ++a) {
            const nmpc_real h = hu[a] < 0 ? -hu[a] : hu[a];
            dec += (qp->r[i][a] + hu[a] / 2) * qp->du[i][a];
            m = h > m ? h : m;
        }
    }
    *model = dec;
    return m;
}

/* Predicted reduction of the merit function phi by the QP step d (docs/formulation.md, "Globalisation"):
 * the model of phi is the QP's least-squares model plus the penalties of the linearised output rows, so
 *   pred = -(g'd + 1/2 d'Hd) + sum over output rows [ penalty(c) - penalty(c + C dz + D du) ],
 * c the rows' margins at the iterate (the QP's -lg and ug). It is >= 0 for the exact QP solution when
 * mu_merit >= the hard rows' multipliers, and 0 only at a stationary point of phi. */
static nmpc_real predicted_decrease(const nmpc_solver *s)
{
    const nmpc_qp *qp = &s->work.qp;
    nmpc_real pred = -s->work.qp_model;
    int i, g, c;
    for (i = 0; i < NMPC_N; ++i)
        for (g = 0; g < NMPC_NG; ++g) {
            nmpc_real d = 0;
            if (row_kind[g] != NMPC_ROW_OUTPUT)
                continue; /* as in the merit: input and rate rows are linear and hold */
            for (c = 0; c < NMPC_NZ; ++c)
                d += qp->C[i][g][c] * qp->dz[i][c];
            for (c = 0; c < NMPC_NU; ++c)
                d += qp->D[i][g][c] * qp->du[i][c];
            pred += row_penalty(s, g, -qp->lg[i][g], qp->ug[i][g]) -
                    row_penalty(s, g, d - qp->lg[i][g], qp->ug[i][g] - d);
        }
    return pred;
}

/* ---- plan bookkeeping ---- */

/* du from the absolute plan u relative to z0's last input */
static void du_from_plan(nmpc_solver *s, const nmpc_real z0[NMPC_NZ])
{
    int i, j;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            s->work.du[i][j] = s->work.u[i][j] - (i == 0 ? z0[NMPC_IU + j] : s->work.u[i - 1][j]);
}

static void plan_from_du(nmpc_solver *s)
{
    int i, j;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            s->work.u[i][j] = (i == 0 ? s->work.z0[NMPC_IU + j] : s->work.u[i - 1][j]) + s->work.du[i][j];
}

/* Warm start (docs/formulation.md): the previous plan shifted by one stage, made feasible for the rate
 * and input bounds stage by stage; without a plan (or warm_start = 0): hold the last input. A non-finite
 * entry becomes the middle of its bounds. */
static void initial_guess(nmpc_solver *s, const nmpc_real z0[NMPC_NZ])
{
    int i, j, g;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j) {
            if (s->work.has_plan && s->opt.warm_start)
                s->work.u[i][j] = s->work.u[i + 1 < NMPC_N ? i + 1 : i][j];
            else
                s->work.u[i][j] = z0[NMPC_IU + j];
        }
    if (!(s->work.has_plan && s->opt.warm_start)) {
        /* hold the last input exactly (du = 0); only a non-finite one is replaced */
        for (i = 0; i < NMPC_N; ++i)
            for (j = 0; j < NMPC_NU; ++j)
                if (!is_finite(s->work.u[i][j]))
                    s->work.u[i][j] = (s->g_lower[j] + s->g_upper[j]) / 2;
        return;
    }
    for (i = 0; i < NMPC_N; ++i) {
        for (j = 0; j < NMPC_NU; ++j)
            if (!is_finite(s->work.u[i][j]))
                s->work.u[i][j] = (s->g_lower[j] + s->g_upper[j]) / 2; /* row j is input j's row */
        for (g = 0; g < NMPC_NG; ++g) {
            int k;
            nmpc_real prev, *u;
            if (row_kind[g] != NMPC_ROW_RATE)
                continue; /* only rate rows here; input rows are applied below, outputs cannot be */
            k = row_index[g];
            prev = i == 0 ? z0[NMPC_IU + k] : s->work.u[i - 1][k];
            u = &s->work.u[i][k];
            if (!is_finite(prev))
                continue;
            if (row_has_lower[g] && *u - prev < s->g_lower[g])
                *u = prev + s->g_lower[g];
            if (row_has_upper[g] && *u - prev > s->g_upper[g])
                *u = prev + s->g_upper[g];
        }
    }
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            s->work.u[i][j] = clamp_to(s->work.u[i][j], s->g_lower[j], s->g_upper[j]);
}

/* NaN check on every exit; returns 1 if the plan and its trajectory are finite */
static int plan_finite(const nmpc_solver *s)
{
    int i, j;
    for (i = 0; i < NMPC_N; ++i) {
        for (j = 0; j < NMPC_NU; ++j)
            if (!is_finite(s->work.u[i][j]))
                return 0;
        for (j = 0; j < NMPC_NY; ++j)
            if (!is_finite(s->work.y[i][j]))
                return 0;
    }
    return 1;
}

/* prev + d, moved inwards where its rounding puts (result - prev) beyond d on the side sign (1: d is an
 * upper bound, -1: a lower one): by the excess e plus about one unit of rounding of u, since u - prev
 * moves in units of u's rounding, which can be coarser than e (u near 1.1 and d near 0.34 in float) */
static nmpc_real step_within(nmpc_real prev, nmpc_real d, int sign)
{
    nmpc_real u = prev + d;
    int k;
    for (k = 0; k < 3; ++k) {
        const nmpc_real e = (u - prev) - d;
        if (!(sign * e > 0))
            break;
        u -= e + (nmpc_real)sign * real_epsilon * NMPC_FABS(u);
    }
    return u;
}

/* Stage i of the plan (its inputs already within their bounds) into its rate bounds relative to stage
 * i - 1 (u_prev at i = 0), without leaving the input bounds: where both cannot hold, the hardware's
 * input bounds win. The QP meets the rate rows only to its tolerance (and float rounding of the sums
 * u_prev + du_0 + ... adds more); the returned plan meets them exactly, as it meets the input bounds.
 * Returns 1 when it changed the plan. */
static int clamp_rates(nmpc_solver *s, int i)
{
    int g, changed = 0;
    for (g = 0; g < NMPC_NG; ++g) {
        const int k = row_index[g];
        nmpc_real prev, u;
        if (row_kind[g] != NMPC_ROW_RATE)
            continue;
        prev = i == 0 ? s->work.z0[NMPC_IU + k] : s->work.u[i - 1][k];
        u = s->work.u[i][k];
        if (!is_finite(prev))
            continue;
        if (row_has_lower[g] && u - prev < s->g_lower[g])
            u = step_within(prev, s->g_lower[g], -1);
        if (row_has_upper[g] && u - prev > s->g_upper[g])
            u = step_within(prev, s->g_upper[g], 1);
        u = clamp_to(u, s->g_lower[k], s->g_upper[k]); /* row k is input k's row */
        if (!(u == s->work.u[i][k])) {
            s->work.u[i][k] = u;
            changed = 1;
        }
    }
    return changed;
}

/* What z, y, row hold when finish() is called */
enum {
    NMPC_TRAJ_STALE = 0,     /* not the plan's: simulate it */
    NMPC_TRAJ_SIMULATED = 1, /* the forward simulation of du from z_0 (merit_backtracking) */
    NMPC_TRAJ_LINEAR = 2     /* RTI: the QP's linearised prediction of its step */
};

/* Final step of every solve: plan from the iterate, clamped to the hardware bounds, with the predicted
 * trajectory the model's response to the returned controls; failures return the fallback. A simulated
 * trajectory is simulated again only when clamping changed the plan. RTI's feedback keeps its linearised
 * prediction (for the cost and the NaN check) and leaves the simulation to get_plan() and prepare(), after
 * the control is out: plan_simulated says which one z, y hold. */
static int finish(nmpc_solver *s, int status, const nmpc_real fallback[NMPC_N][NMPC_NU], int traj)
{
    int i, j, changed;
    const int failed = status == NMPC_NAN_DETECTED || status == NMPC_QP_FAILURE || status == NMPC_INFEASIBLE;
    int linear = !failed && traj == NMPC_TRAJ_LINEAR;
    changed = failed || traj == NMPC_TRAJ_STALE;
    if (!failed)
        plan_from_du(s);
    for (i = 0; i < NMPC_N; ++i) {
        for (j = 0; j < NMPC_NU; ++j) {
            nmpc_real u = s->work.u[i][j];
            if (failed || !is_finite(u))
                u = fallback[i][j];
            u = clamp_to(u, s->g_lower[j], s->g_upper[j]);
            if (!(u == s->work.u[i][j]))
                changed = 1;
            s->work.u[i][j] = u;
        }
        if (clamp_rates(s, i))
            changed = 1;
    }

    if (linear)
        changed = 0; /* the prediction stays the QP's (clamping moves an input by the QP's tolerance at
                      * most); get_plan() and prepare() simulate the clamped plan */
    if (changed) {
        for (i = 0; i < NMPC_NZ; ++i)
            s->work.z[0][i] = s->work.z0[i]; /* the measured z_0 (RTI linearised at a predicted one) */
        du_from_plan(s, s->work.z0);
        simulate(s, s->work.du, s->work.z, s->work.y, s->work.row, NMPC_SIM_VALUES, NULL);
        s->work.lin_valid = 0; /* the Jacobians, if any, are those of the iterate before clamping */
    }
    if (!failed && !plan_finite(s)) {
        status = NMPC_NAN_DETECTED;
        linear = 0;
        for (i = 0; i < NMPC_N; ++i)
            for (j = 0; j < NMPC_NU; ++j)
                s->work.u[i][j] = clamp_to(fallback[i][j], s->g_lower[j], s->g_upper[j]);
        for (i = 0; i < NMPC_NZ; ++i)
            s->work.z[0][i] = s->work.z0[i];
        du_from_plan(s, s->work.z0);
        simulate(s, s->work.du, s->work.z, s->work.y, s->work.row, NMPC_SIM_VALUES, NULL);
        s->work.lin_valid = 0;
    }
    s->stats.cost = merit(s, s->work.du, s->work.z,
                                   s->work.y, s->work.row);
    s->stats.status = status;
    if (status == NMPC_NAN_DETECTED || status == NMPC_QP_FAILURE || status == NMPC_INFEASIBLE)
        s->stats.stop_reason = NMPC_STOP_FAILURE;
    s->work.has_plan = 1;
    s->work.plan_simulated = !linear;
    return status;
}

/* RTI's trust region: the input rows' bounds of the prepared QP, relative to the plan, are cut to
 * +- opt.rti_input_step_limit of the input's range (in the rows' normalised units). Holding the plan
 * (du = 0) stays feasible, since the plan is within the hardware bounds. */
static void limit_rti_input_steps(nmpc_solver *s)
{
    int i, g;
    if (!(s->opt.rti_input_step_limit > 0))
        return;
    for (i = 0; i < NMPC_N; ++i)
        for (g = 0; g < NMPC_NG; ++g)
            if (row_kind[g] == NMPC_ROW_INPUT) {
                const nmpc_real t = s->opt.rti_input_step_limit * (s->g_upper[g] - s->g_lower[g]) / row_scale(g);
                if (s->work.qp.lg[i][g] < -t)
                    s->work.qp.lg[i][g] = -t;
                if (s->work.qp.ug[i][g] > t)
                    s->work.qp.ug[i][g] = t;
            }
}

static int qp_status_to_solver(int qp_status)
{
    switch (qp_status) {
    case NMPC_QP_SUCCESS:
        return NMPC_SUCCESS;
    case NMPC_QP_NAN:
        return NMPC_NAN_DETECTED;
    case NMPC_QP_INFEASIBLE:
        return NMPC_INFEASIBLE;
    default:
        return NMPC_QP_FAILURE;
    }
}

/* A QP at its iteration limit or stalled (qp.h) whose residuals are within NMPC_QP_NEARLY_CONVERGED
 * (1e3) x the tolerance and whose mu is within that of its target counts as solved: its step is still
 * a good direction (float QPs stall there when their residuals reach the rounding level). A large mu
 * would mean a point far inside the bounds. */
static int qp_nearly_converged(const nmpc_qp *qp)
{
    const nmpc_real mu_tol = NMPC_QP_MU_TOLERANCE(qp);
    const nmpc_real f = NMPC_QP_NEARLY_CONVERGED;
    return qp->res_primal <= f * qp->tolerance && qp->res_dual <= f * qp->tolerance && qp->mu <= f * mu_tol;
}

/* the QP's status as the SQP takes it: SUCCESS also for one at its limit or stalled that is nearly
 * converged (its step is still a good direction) */
static int qp_accepted_status(const nmpc_qp *qp, int qp_status)
{
    if ((qp_status == NMPC_QP_MAXITER || qp_status == NMPC_QP_STALLED) && qp_nearly_converged(qp))
        return NMPC_QP_SUCCESS;
    return qp_status;
}

static void reset_stats(nmpc_solver *s)
{
    nmpc_stats *t = &s->stats;
    t->status = t->sqp_iterations = t->qp_iterations = t->qp_iterations_max = t->line_search_steps = t->qp_status = 0;
    t->stop_reason = NMPC_STOP_ITERATIONS;
    t->qp_retries = t->damped_qps = 0;
    t->kkt_stationarity = t->kkt_constraint = t->defect = t->cost = 0;
    t->time_total = t->time_linearize = t->time_qp = t->time_line_search = t->time_feedback = 0;
}

/* The largest diagonal entry of the QP's Hessian in du (Rd + Lu'Lu), in the inputs' normalised units
 * (times s_u^2): the scale of the damping and regularisation below; 1 where it is 0 */
static nmpc_real input_curvature(const nmpc_solver *s)
{
    const nmpc_qp *qp = &s->work.qp;
    nmpc_real m = 0;
    int i, j, k;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j) {
            nmpc_real h = qp->Rd[i][j][j];
            for (k = 0; k < NMPC_QP_NL; ++k)
                h += qp->Lu[i][k][j] * qp->Lu[i][k][j];
            h *= s_u[j] * s_u[j];
            m = h > m ? h : m;
        }
    return m > 0 ? m : 1;
}

/* adds f x input_curvature to the Hessian's du diagonal (in the normalised units of each input): the
 * Levenberg-Marquardt damping of a step after a failed line search, and the regularisation of a QP
 * whose factorisation failed */
static void damp_inputs(nmpc_solver *s, nmpc_real f)
{
    const nmpc_real h = f * input_curvature(s);
    int i, j;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            s->work.qp.Rd[i][j][j] += h / (s_u[j] * s_u[j]);
}

/* Solves the assembled QP; where it fails (not solved, not nearly, not infeasible), solves it again
 * before the SQP gives up: cold if it was warm-started (an interior point's warm start can cycle, mu
 * alternating between two values to the iteration limit), then up to three times with the Hessian's
 * du diagonal raised by 1e-6, 1e-4, 1e-2 of its largest entry (a factorisation that failed: an input
 * without weight leaves a pivot at the regularisation, below float's resolution). A solvable QP costs
 * nothing more. Returns the accepted QP status; accounts the statistics of every attempt. */
static int solve_qp_retrying(nmpc_solver *s)
{
    const int attempts = 4 + (s->work.qp.warm_start != 0);
    nmpc_real f = (nmpc_real)1e-6;
    int st, attempt;
    for (attempt = 1;; ++attempt) {
        st = nmpc_qp_solve(&s->work.qp);
        s->stats.qp_status = st;
        s->stats.qp_iterations += s->work.qp.iterations;
        if (s->work.qp.iterations > s->stats.qp_iterations_max)
            s->stats.qp_iterations_max = s->work.qp.iterations;
        st = qp_accepted_status(&s->work.qp, st);
        if (st == NMPC_QP_SUCCESS || st == NMPC_QP_INFEASIBLE || attempt == attempts)
            return st;
        ++s->stats.qp_retries;
        if (s->work.qp.warm_start) {
            s->work.qp.warm_start = 0;
            continue;
        }
        damp_inputs(s, f);
        f *= 100;
    }
}

/* one QP at the current iterate: linearise (unless the line search's accepted trial already did), assemble,
 * solve; returns the solver status of the QP and accounts its statistics */
static int solve_qp_at_iterate(nmpc_solver *s, int it)
{
    NMPC_TIMED(double t0 = NMPC_CLOCK_SECONDS(), t1;)
    int st;
    if (!s->work.lin_valid) {
        if (s->opt.line_search || it == 0) {
            linearize_simulated(s);
            s->stats.defect = 0;
        } else {
            s->stats.defect = linearize_at_iterate(s);
        }
        s->work.lin_valid = 1;
    }
    build_qp(s);
    NMPC_TIMED(t1 = NMPC_CLOCK_SECONDS(); s->stats.time_linearize += t1 - t0;)
    /* SQP iterations after the first: the previous QP's multipliers and soft slacks are a good start
     * for this one, which is linearised at the iterate that QP's step led to */
    s->work.qp.warm_start = s->opt.qp_warm_start && it > 0;
#if NMPC_QP_METHOD != NMPC_QP_ACTIVE_SET
    /* the interior points' first QP of a solve: the last solve's last QP, one cycle earlier, if it was
     * solved. The active set's first QP starts cold (its hot start is for nearby QPs of one solve). */
    if (it == 0)
        s->work.qp.warm_start = s->opt.qp_warm_start && s->work.qp_solved;
#endif
    if (s->work.damping > 0) {
        damp_inputs(s, s->work.damping);
        ++s->stats.damped_qps;
    }
    st = solve_qp_retrying(s);
    NMPC_TIMED(s->stats.time_qp += NMPC_CLOCK_SECONDS() - t1;)
    s->work.qp_solved = st == NMPC_QP_SUCCESS;
    return qp_status_to_solver(st);
}

/* the status of an iterate where no resolvable merit decrease is left: SUCCESS if the hard rows hold */
static int converged_status(const nmpc_solver *s)
{
    return s->stats.kkt_constraint <= s->opt.tol_constraint ? NMPC_SUCCESS : NMPC_MINSTEP;
}

/* trials of the line search beyond max_line_search_steps, accepted on any resolvable decrease of phi */
#define NMPC_LS_EXTRA_TRIALS 4

/* What line_search() did */
enum {
    NMPC_LS_CONVERGED = 0, /* no step: nothing resolvable left to gain (*status SUCCESS, or MINSTEP with
                            * the hard rows violated) */
    NMPC_LS_STEP = 1,      /* a step was taken */
    NMPC_LS_NO_DECREASE = 2, /* no trial decreased phi (*status MINSTEP unless the solve goes on) */
    NMPC_LS_STALLED = 3      /* a step of the extra trials, decreasing phi by less than NMPC_LS_STALL
                              * of it: the iterate sits on a kink that the QP's one-sided
                              * linearisation cannot see past (*status as for CONVERGED) */
};

/* relative decrease of phi below which a step of the extra trials ends the solve: double 1e-6, float
 * 2.4e-3 (20 x the float merit's resolution of 1000 units of rounding, which the kinks' plain-decrease
 * steps reach at every iteration without getting anywhere) */
#define NMPC_LS_STALL ((nmpc_real)1e-6 + 20000 * real_epsilon)

/* penalty on hard output rows: above 1.1 x their largest multiplier in the last QP, never decreasing
 * within a solve */
static void raise_merit_penalty(nmpc_solver *s)
{
    int i, g;
    for (i = 0; i < NMPC_N; ++i)
        for (g = 0; g < NMPC_NG; ++g)
            if (row_kind[g] == NMPC_ROW_OUTPUT && !row_soft[g]) {
                const nmpc_real lam = s->work.qp.lam_lg[i][g] > s->work.qp.lam_ug[i][g] ? s->work.qp.lam_lg[i][g] : s->work.qp.lam_ug[i][g];
                if (11 * lam / 10 > s->work.mu_merit)
                    s->work.mu_merit = 11 * lam / 10;
            }
}

/* Merit backtracking along the QP's du from the current iterate (docs/formulation.md, "Globalisation").
 * Trials alpha = 1, 1/2, ...: the first max_line_search_steps accepted by the Armijo test on the
 * predicted reduction pred, then NMPC_LS_EXTRA_TRIALS more accepted on any decrease of phi beyond its
 * resolution (on a kink of the model, a ReLU or a soft bound, pred is the one-sided model of the step's
 * side and can overstate the decrease that any alpha achieves). pred below minus the resolution is the
 * QP's own inaccuracy (a step leaving soft rows violated by less than its tolerance): the full step is
 * tried on plain decrease, and the iterate is converged if it fails. last: this is the solve's last
 * iteration (no linearisation follows). Returns NMPC_LS_*. */
static int line_search(nmpc_solver *s, int last, int *status)
{
    nmpc_real du_try[NMPC_N][NMPC_NU], z_try[NMPC_N + 1][NMPC_NZ], y_try[NMPC_N + 1][NMPC_NY];
    nmpc_real row_try[NMPC_N][NMPC_NG];
    nmpc_real phi0, pred, resolution, alpha = 1;
    int i, j, a, ls, trials, probe = 0;
    raise_merit_penalty(s);
    /* phi of the iterate: the accepted trial's value, unless the penalty has grown since */
    if (!(s->work.merit_mu == s->work.mu_merit)) {
        s->work.merit_cur = merit(s, s->work.du, s->work.z,
                                      s->work.y, s->work.row);
        s->work.merit_mu = s->work.mu_merit;
    }
    phi0 = s->work.merit_cur;
    pred = predicted_decrease(s);
    resolution = 1000 * real_epsilon * phi0;
    if (pred <= resolution) {
        /* nothing the merit could resolve is left to gain, unless the QP's inaccuracy hides it */
        if (!(pred < -resolution)) {
            *status = converged_status(s);
            return NMPC_LS_CONVERGED;
        }
        probe = 1;
    }
    trials = probe ? 1 : s->opt.max_line_search_steps + NMPC_LS_EXTRA_TRIALS;
    for (ls = 0; ls < trials; ++ls) {
        /* The full step is usually accepted, and the next iteration linearises where it ends: its simulation
         * takes the Jacobians too (into the QP's A, B and Yz, Yu, which this QP no longer needs), those the
         * Jacobian cache has at once and the others only if the step is kept. After a reference step the
         * full step is often rejected, at new ReLU patterns in every stage: their Jacobians, a third of
         * such a cycle's cache misses, are then never computed. */
        const int jac = ls == 0 && !last;
        unsigned char missing[NMPC_N + 1];
        int n_missing;
        nmpc_real phi;
        for (i = 0; i < NMPC_N; ++i)
            for (j = 0; j < NMPC_NU; ++j)
                du_try[i][j] = s->work.du[i][j] + alpha * s->work.qp.du[i][j];
        for (a = 0; a < NMPC_NZ; ++a)
            z_try[0][a] = s->work.z0[a];
        n_missing = simulate(s, du_try, z_try, y_try, row_try, jac ? NMPC_SIM_JAC_IF_CACHED : NMPC_SIM_VALUES, missing);
        s->work.lin_valid = 0;
        phi = merit(s, du_try, z_try,
                             y_try, row_try);
        if (!probe && ls < s->opt.max_line_search_steps ? phi <= phi0 - alpha * pred / 10000 : phi < phi0 - resolution) {
            adopt_trial(s, du_try, z_try, y_try, row_try);
            if (n_missing > 0)
                jacobians_of_missing(s, missing);
            s->work.lin_valid = jac;
            s->work.merit_cur = phi;
            if (!probe && ls >= s->opt.max_line_search_steps && phi0 - phi <= NMPC_LS_STALL * phi0) {
                *status = converged_status(s);
                return NMPC_LS_STALLED;
            }
            return NMPC_LS_STEP;
        }
        alpha /= 2;
        ++s->stats.line_search_steps;
    }
    if (probe) {
        *status = converged_status(s);
        return NMPC_LS_CONVERGED;
    }
    *status = NMPC_MINSTEP;
    return NMPC_LS_NO_DECREASE;
}

/* RTI's prediction of its step from the linearisation (z, y, row at z0_lin and the shifted plan; A, B in the
 * QP, Yz, Yu, C, D): z_i + dz_i, y_i + Yz dz_i + Yu du_i, row_i + C dz_i + D du_i, with dz_0 = z_0 - z0_lin.
 * It costs O(N NZ (NY + NG)) instead of N model evaluations; get_plan() and the next prepare() simulate
 * the plan exactly when they need it. */
static void linear_prediction(nmpc_solver *s)
{
    const nmpc_qp *qp = &s->work.qp;
    int i, a, k, c;
    for (i = 0; i <= NMPC_N; ++i) {
        for (k = 0; k < NMPC_NY && (i < NMPC_N || NMPC_HAS_TERMINAL); ++k) {
            nmpc_real d = 0;
            for (c = 0; c < NMPC_NZ; ++c)
                d += s->work.Yz[i][k][c] * qp->dz[i][c];
            for (c = 0; c < NMPC_NU && i < NMPC_N; ++c)
                d += s->work.Yu[i][k][c] * qp->du[i][c];
            s->work.y[i][k] += d;
        }
        for (k = 0; k < NMPC_NG && i < NMPC_N; ++k) {
            nmpc_real d = 0;
            for (c = 0; c < NMPC_NZ; ++c)
                d += qp->C[i][k][c] * qp->dz[i][c];
            for (c = 0; c < NMPC_NU; ++c)
                d += qp->D[i][k][c] * qp->du[i][c];
            s->work.row[i][k] += d;
        }
        for (a = 0; a < NMPC_NZ; ++a)
            s->work.z[i][a] = i == 0 ? s->work.z0[a] : s->work.z[i][a] + qp->dz[i][a];
    }
}

/* z_1 of the plan, the model's response to u_0 from the plan's z_0 (exact: z, y may hold RTI's linearised
 * prediction) */
static void plan_next_state(const nmpc_solver *s, nmpc_real z1[NMPC_NZ])
{
    nmpc_real du0[NMPC_NU], y0[NMPC_NY];
    int j;
    if (s->work.plan_simulated) {
        for (j = 0; j < NMPC_NZ; ++j)
            z1[j] = s->work.z[1][j];
        return;
    }
    for (j = 0; j < NMPC_NU; ++j)
        du0[j] = s->work.u[0][j] - s->work.z[0][NMPC_IU + j];
    stage_eval(NULL, s->work.z[0], du0, z1, y0, NULL, NULL, NULL, NULL, 0);
}

/* The QP model's change of phi by the step (dz, du) from its linearisation point: g'd + d'Hd/2 plus the
 * change of the linearised output rows' penalties (predicted_decrease's model at any step, negated) */
static nmpc_real model_change(const nmpc_solver *s, nmpc_real (*dz)[NMPC_NZ], nmpc_real (*du)[NMPC_NU])
{
    const nmpc_qp *qp = &s->work.qp;
    const nmpc_real zero[NMPC_NU] = {0};
    nmpc_real m = 0, hz[NMPC_NZ], hu[NMPC_NU];
    int i, a, g, c;
    for (i = 0; i <= NMPC_N; ++i) {
        nmpc_qp_hessian_times(qp, i, dz[i], i < NMPC_N ? du[i] : zero, hz, hu);
        for (a = 0; a < NMPC_NZ; ++a)
            m += (qp->q[i][a] + hz[a] / 2) * dz[i][a];
        for (a = 0; a < NMPC_NU && i < NMPC_N; ++a)
            m += (qp->r[i][a] + hu[a] / 2) * du[i][a];
        for (g = 0; g < NMPC_NG && i < NMPC_N; ++g) {
            nmpc_real d = 0;
            if (row_kind[g] != NMPC_ROW_OUTPUT)
                continue; /* as in the merit: input and rate rows are linear and hold */
            for (c = 0; c < NMPC_NZ; ++c)
                d += qp->C[i][g][c] * dz[i][c];
            for (c = 0; c < NMPC_NU; ++c)
                d += qp->D[i][g][c] * du[i][c];
            m += row_penalty(s, g, d - qp->lg[i][g], qp->ug[i][g] - d) - row_penalty(s, g, -qp->lg[i][g], qp->ug[i][g]);
        }
    }
    return m;
}

/* RTI's acceptance test (merit_backtracking; docs/formulation.md, "Warm start and shift"): the feedback's
 * step du + alpha qp.du, alpha = 1, 1/2, ... (max_line_search_steps trials, at least one), simulated from
 * the measured z_0, is kept at the first alpha whose merit is no larger than that of the prepared plan
 * (alpha = 0) from the same z_0; if none is, the prepared plan is kept. The full step is kept at once,
 * without simulating the prepared plan, when its merit is no larger than the QP model's prediction of
 * the prepared plan's: the exact merit at the linearisation plus the model's change by dz_0 (through A,
 * du = 0), no model evaluation; equal to the exact one when the measurement is the prediction. Leaves
 * z, y, row the simulation of the kept plan (plan_simulated). */
static void rti_accept(nmpc_solver *s)
{
    nmpc_real du_try[NMPC_N][NMPC_NU], z_try[NMPC_N + 1][NMPC_NZ], y_try[NMPC_N + 1][NMPC_NY];
    nmpc_real row_try[NMPC_N][NMPC_NG], dz0[NMPC_N + 1][NMPC_NZ], du0[NMPC_N][NMPC_NU];
    nmpc_real phi0 = 0, phi_hat, alpha = 1;
    int i, j, a, c, ls, have_phi0 = 0;
    const int trials = s->opt.max_line_search_steps > 1 ? s->opt.max_line_search_steps : 1;
    const nmpc_qp *qp = &s->work.qp;
    raise_merit_penalty(s);
    for (a = 0; a < NMPC_NZ; ++a)
        dz0[0][a] = qp->dz0[a];
    for (i = 0; i < NMPC_N; ++i) {
        for (a = 0; a < NMPC_NZ; ++a) {
            nmpc_real v = 0;
            for (c = 0; c < NMPC_NZ; ++c)
                v += qp->A[i][a][c] * dz0[i][c];
            dz0[i + 1][a] = v;
        }
        for (j = 0; j < NMPC_NU; ++j)
            du0[i][j] = 0;
    }
    phi_hat = merit(s, s->work.du, s->work.z, s->work.y, s->work.row) + model_change(s, dz0, du0); /* z, y, row: the linearisation's */
    for (a = 0; a < NMPC_NZ; ++a)
        z_try[0][a] = s->work.z0[a];
    for (ls = 0; ls < trials; ++ls) {
        nmpc_real phi;
        for (i = 0; i < NMPC_N; ++i)
            for (j = 0; j < NMPC_NU; ++j)
                du_try[i][j] = s->work.du[i][j] + alpha * qp->du[i][j];
        simulate(s, du_try, z_try, y_try, row_try, NMPC_SIM_VALUES, NULL);
        phi = merit(s, du_try, z_try, y_try, row_try);
        if (!(ls == 0 && phi <= phi_hat) && !have_phi0) { /* the prepared plan from the measured z_0 */
            for (a = 0; a < NMPC_NZ; ++a)
                s->work.z[0][a] = s->work.z0[a];
            simulate(s, s->work.du, s->work.z, s->work.y, s->work.row, NMPC_SIM_VALUES, NULL);
            phi0 = merit(s, s->work.du, s->work.z, s->work.y, s->work.row);
            have_phi0 = 1;
        }
        if ((ls == 0 && phi <= phi_hat) || phi <= phi0) {
            adopt_trial(s, du_try, z_try, y_try, row_try);
            return;
        }
        alpha /= 2;
        ++s->stats.line_search_steps;
    }
}

/* ---- drivers ---- */

/* The SQP from z0 (s->work.z0) with at most max_iterations iterations, from the shifted plan: the whole
 * solve() outside RTI (preparation = 0), and RTI's advanced-step preparation from the predicted state
 * (preparation = 1: no deadline, no defect report, and the last iteration's full-step trial takes the
 * Jacobians, since prepare() linearises where it ends: lin_valid says whether they are there). */
static int sqp(nmpc_solver *s, int max_iterations, int preparation)
{
    nmpc_real fallback[NMPC_N][NMPC_NU];
    NMPC_TIMED(const double t_start = NMPC_CLOCK_SECONDS();)
    int it, i, j, a, simulated = 0, status = NMPC_MAXITER, stop = NMPC_STOP_ITERATIONS;
    const int bounded = !preparation && s->opt.deadline_us > 0 && (s->opt.clock_us != NULL || NMPC_HAVE_CLOCK);
    long long c_start = 0, c_iter = 0, longest = 0;
    reset_stats(s);
    residual_weights(s);
    initial_guess(s, s->work.z0);
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            fallback[i][j] = s->work.u[i][j];
    du_from_plan(s, s->work.z0);
    for (a = 0; a < NMPC_NZ; ++a)
        s->work.z[0][a] = s->work.z0[a];
    s->work.mu_merit = 10;
    s->work.merit_mu = -1; /* phi of the iterate not known */
    s->work.lin_valid = 0;
    s->work.damping = 0;
    if (bounded)
        c_start = c_iter = now_us(s);
    for (it = 0; it < max_iterations; ++it) {
        int qs, ls;
        if (bounded && it > 0) {
            /* time-bounded mode: no iteration that the longest one so far says would end past the deadline */
            const long long c = now_us(s);
            if (c - c_iter > longest)
                longest = c - c_iter;
            c_iter = c;
            if (c - c_start + longest > (long long)s->opt.deadline_us) {
                stop = NMPC_STOP_DEADLINE;
                break;
            }
        }
        s->stats.sqp_iterations = it + 1;
        qs = solve_qp_at_iterate(s, it);
        simulated = s->opt.line_search; /* merit_backtracking: z is the simulation of du from here on */
        if (qs != NMPC_SUCCESS) {
            status = qs;
            break;
        }
        s->stats.kkt_stationarity = step_products(&s->work.qp, &s->work.qp_model);
        s->stats.kkt_constraint = hard_violation(s) + s->stats.defect;
        if (s->stats.kkt_stationarity <= s->opt.tol_stationarity && s->stats.kkt_constraint <= s->opt.tol_constraint) {
            status = NMPC_SUCCESS;
            stop = NMPC_STOP_CONVERGED;
            break;
        }
        if (!s->opt.line_search) {
            /* full step on (z, du), acados-style; defects enter the next QP */
            for (i = 0; i < NMPC_N; ++i) {
                for (j = 0; j < NMPC_NU; ++j)
                    s->work.du[i][j] += s->work.qp.du[i][j];
                for (a = 0; a < NMPC_NZ; ++a)
                    s->work.z[i + 1][a] += s->work.qp.dz[i + 1][a];
            }
            s->work.lin_valid = 0;
            continue;
        }
        {
            NMPC_TIMED(const double t_ls = NMPC_CLOCK_SECONDS();)
            ls = line_search(s, it + 1 == max_iterations && !preparation, &status);
            NMPC_TIMED(s->stats.time_line_search += NMPC_CLOCK_SECONDS() - t_ls;)
        }
        if (ls == NMPC_LS_STEP) {
            /* a damped step was accepted: the next QP is damped less, and undamped below the start */
            s->work.damping = s->work.damping > NMPC_DAMPING_START ? s->work.damping / 100 : 0;
            continue;
        }
        if (ls == NMPC_LS_CONVERGED || ls == NMPC_LS_STALLED) {
            stop = status == NMPC_SUCCESS ? NMPC_STOP_CONVERGED : NMPC_STOP_NO_DECREASE;
            break;
        }
        /* No trial decreased phi. With iterations left the solve does not end here: the same iterate's
         * QP again, Levenberg-Marquardt damped (its step shorter and turned towards steepest descent),
         * damping x100 per failure. A step that the most damped QP cannot improve on, by any trial, is
         * below what phi resolves: the iterate is a minimum at the merit's resolution (a kink). */
        if (s->work.damping >= NMPC_DAMPING_MAX) {
            status = converged_status(s);
            stop = status == NMPC_SUCCESS ? NMPC_STOP_CONVERGED : NMPC_STOP_NO_DECREASE;
            break;
        }
        if (it + 1 == max_iterations) {
            stop = NMPC_STOP_NO_DECREASE;
            break;
        }
        s->work.damping = s->work.damping > 0 ? 100 * s->work.damping : NMPC_DAMPING_START;
        status = NMPC_MAXITER;
    }
    if (!preparation && !s->opt.line_search && status != NMPC_SUCCESS && status == NMPC_MAXITER) {
        /* defect of the last full-step iterate, reported before the re-simulation in finish() */
        nmpc_real zn[NMPC_NZ], yy[NMPC_NY];
        s->stats.defect = 0;
        for (i = 0; i < NMPC_N; ++i) {
            stage_eval(NULL, s->work.z[i], s->work.du[i], zn, yy, NULL, NULL, NULL, NULL, 0);
            for (a = 0; a < NMPC_NZ; ++a) {
                const nmpc_real d = zn[a] > s->work.z[i + 1][a] ? zn[a] - s->work.z[i + 1][a] : s->work.z[i + 1][a] - zn[a];
                if (d > s->stats.defect)
                    s->stats.defect = d;
            }
        }
    }
    s->stats.stop_reason = stop;
    status = finish(s, status, (const nmpc_real (*)[NMPC_NU])fallback,
                             simulated ? NMPC_TRAJ_SIMULATED : NMPC_TRAJ_STALE);
    NMPC_TIMED(s->stats.time_total = NMPC_CLOCK_SECONDS() - t_start;)
    return status;
}

int nmpc_solver_solve(nmpc_solver *s)
{
    if (s->opt.rti) {
        nmpc_solver_prepare(s);
        return nmpc_solver_feedback(s);
    }
    return sqp(s, s->opt.max_sqp_iterations, 0);
}

int nmpc_solver_prepare(nmpc_solver *s)
{
    NMPC_TIMED(const double t0 = NMPC_CLOCK_SECONDS();)
    const int iterated = s->opt.rti_preparation_iterations > 0 && s->work.has_plan;
    int a;
    /* linearise at the state the previous plan predicted for this cycle (or the last measurement) */
    if (s->work.has_plan)
        plan_next_state(s, s->work.z0_lin);
    else
        for (a = 0; a < NMPC_NZ; ++a)
            s->work.z0_lin[a] = s->work.z0[a];
    if (iterated) {
        /* advanced step (docs/formulation.md, "Advanced-step preparation"): the SQP's iterations from
         * the predicted state improve the shifted plan before it is linearised; z0 holds the predicted
         * state for them, and the last measurement again after (feedback() takes the new one) */
        nmpc_real z0_measured[NMPC_NZ];
        for (a = 0; a < NMPC_NZ; ++a) {
            z0_measured[a] = s->work.z0[a];
            s->work.z0[a] = s->work.z0_lin[a];
        }
        sqp(s, s->opt.rti_preparation_iterations, 1);
        for (a = 0; a < NMPC_NZ; ++a)
            s->work.z0[a] = z0_measured[a];
    } else {
        residual_weights(s); /* (sqp() sets them for its iterations) */
        initial_guess(s, s->work.z0_lin);
    }
    reset_stats(s); /* the iterations' statistics are not this call's */
    if (!(iterated && s->work.lin_valid)) { /* else the iterations' last iterate is linearised already */
        du_from_plan(s, s->work.z0_lin);
        for (a = 0; a < NMPC_NZ; ++a)
            s->work.z[0][a] = s->work.z0_lin[a];
        linearize_simulated(s);
    }
    build_qp(s);
    limit_rti_input_steps(s);
    nmpc_qp_prepare(&s->work.qp); /* the condensed method condenses the matrices here, before the measurement */
    s->stats.defect = 0;
    s->work.mu_merit = 10; /* the acceptance test's penalty on hard output rows, raised by the feedback's QP */
    s->work.lin_valid = 0; /* the iterate of solve() is not this one */
    NMPC_TIMED(s->stats.time_linearize = NMPC_CLOCK_SECONDS() - t0;)
    s->work.prepared = 1;
    s->stats.status = NMPC_READY;
    return NMPC_READY;
}

int nmpc_solver_feedback(nmpc_solver *s)
{
    nmpc_real fallback[NMPC_N][NMPC_NU];
    NMPC_TIMED(double t0; double t1;)
    int i, j, a, status, qs, traj = NMPC_TRAJ_STALE;
    if (!s->work.prepared)
        nmpc_solver_prepare(s);
    NMPC_TIMED(t0 = NMPC_CLOCK_SECONDS();)
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            fallback[i][j] = s->work.u[i][j];
    for (a = 0; a < NMPC_NZ; ++a)
        s->work.qp.dz0[a] = s->work.z0[a] - s->work.z0_lin[a];
#if NMPC_QP_METHOD != NMPC_QP_ACTIVE_SET
    /* the interior points start from the last QP's multipliers and soft slacks: this QP is the last
     * feedback's one cycle later, or the advanced-step iterations' last QP at a nearby state
     * (docs/formulation.md, "Warm start and shift"). The active set starts cold: its hot start from
     * the last active set takes more changes in RTI. */
    s->work.qp.warm_start = s->opt.qp_warm_start && s->work.qp_solved;
#endif
    qs = nmpc_qp_solve_prepared(&s->work.qp);
    if (s->work.qp.warm_start && qp_accepted_status(&s->work.qp, qs) != NMPC_QP_SUCCESS && qs != NMPC_QP_INFEASIBLE) {
        /* a warm start that cycles: once more cold (solve_qp_retrying, without its regularisation
         * steps, which would need the condensing again after the measurement) */
        s->work.qp.warm_start = 0;
        ++s->stats.qp_retries;
        qs = nmpc_qp_solve_prepared(&s->work.qp);
    }
    NMPC_TIMED(t1 = NMPC_CLOCK_SECONDS(); s->stats.time_qp = t1 - t0;)
    s->stats.qp_status = qs;
    s->stats.qp_iterations = s->stats.qp_iterations_max = s->work.qp.iterations;
    s->stats.sqp_iterations = 1;
    qs = qp_accepted_status(&s->work.qp, qs);
    status = qp_status_to_solver(qs);
    s->work.qp_solved = status == NMPC_SUCCESS;
    if (status == NMPC_SUCCESS) {
        s->stats.kkt_stationarity = step_products(&s->work.qp, &s->work.qp_model);
        s->stats.kkt_constraint = hard_violation(s) + s->stats.defect;
        /* as in acados a solved QP reports SUCCESS, also where the acceptance test keeps the prepared plan */
        if (s->opt.line_search) {
            NMPC_TIMED(const double t_ls = NMPC_CLOCK_SECONDS();)
            rti_accept(s);
            NMPC_TIMED(s->stats.time_line_search = NMPC_CLOCK_SECONDS() - t_ls;)
            traj = NMPC_TRAJ_SIMULATED;
        } else {
            /* fixed_step: the full step of one Gauss-Newton iteration */
            for (i = 0; i < NMPC_N; ++i)
                for (j = 0; j < NMPC_NU; ++j)
                    s->work.du[i][j] += s->work.qp.du[i][j];
            linear_prediction(s);
            traj = NMPC_TRAJ_LINEAR;
        }
    }
    status = finish(s, status, (const nmpc_real (*)[NMPC_NU])fallback, traj);
    s->work.prepared = 0;
    NMPC_TIMED(s->stats.time_feedback = NMPC_CLOCK_SECONDS() - t0;
               s->stats.time_total = s->stats.time_linearize + s->stats.time_feedback;)
    return status;
}

/* ---- API ---- */

int nmpc_solver_init(nmpc_solver *s)
{
    int i, j;
    for (i = 0; i <= NMPC_N; ++i)
        for (j = 0; j < NMPC_NY; ++j)
            s->y_ref[i][j] = default_y_ref[i][j];
    for (j = 0; j < NMPC_NU; ++j) {
        s->u_ref[j] = default_u_ref[j];
        s->w_u[j] = default_w_u[j];
        s->w_du[j] = default_w_du[j];
    }
    for (j = 0; j < NMPC_NY; ++j)
        s->w_y[j] = default_w_y[j];
    for (j = 0; j < NMPC_NG; ++j) {
        s->g_lower[j] = default_g_lower[j];
        s->g_upper[j] = default_g_upper[j];
        s->zl[j] = default_zl[j];
        s->zu[j] = default_zu[j];
        s->Zl[j] = default_Zl[j];
        s->Zu[j] = default_Zu[j];
    }
    for (j = 0; j < NMPC_NY; ++j) {
        s->dist_gain[j] = default_dist_gain[j];
        s->y_dist[j] = 0;
    }
    s->terminal_weight = NMPC_DEFAULT_TERMINAL_WEIGHT;
#if NMPC_QP_METHOD == NMPC_QP_ACTIVE_SET
    s->work.qp.active_set.n_active = s->work.qp.condensing.n_soft = 0; /* no last active set for the QP's hot start yet */
#endif
    s->opt.rti = NMPC_DEFAULT_RTI;
    s->opt.max_sqp_iterations = NMPC_DEFAULT_MAX_SQP_ITERATIONS;
    s->opt.tol_stationarity = NMPC_DEFAULT_TOL_STATIONARITY;
    s->opt.tol_constraint = NMPC_DEFAULT_TOL_CONSTRAINT;
    s->opt.line_search = NMPC_DEFAULT_LINE_SEARCH;
    s->opt.max_line_search_steps = NMPC_DEFAULT_MAX_LINE_SEARCH_STEPS;
    s->opt.regularization = NMPC_DEFAULT_REGULARIZATION;
    s->opt.qp_max_iterations = NMPC_DEFAULT_QP_MAX_ITERATIONS;
    s->opt.qp_tolerance = NMPC_DEFAULT_QP_TOLERANCE;
    s->opt.qp_complementarity_tolerance = NMPC_DEFAULT_QP_COMPLEMENTARITY_TOLERANCE;
    s->opt.rti_input_step_limit = NMPC_DEFAULT_RTI_INPUT_STEP_LIMIT;
    s->opt.rti_preparation_iterations = NMPC_DEFAULT_RTI_PREPARATION_ITERATIONS;
    s->opt.qp_warm_start = NMPC_DEFAULT_QP_WARM_START;
    s->opt.warm_start = 1;
    s->opt.jacobian_cache = NMPC_DEFAULT_JACOBIAN_CACHE;
    s->opt.deadline_us = 0;
    s->opt.clock_us = NULL;
    s->opt.clock_context = NULL;
    nmpc_jac_cache_init(&s->work.jac_cache);
    for (i = 0; i < NMPC_NZ; ++i)
        s->work.z0[i] = s->work.z0_lin[i] = 0;
    s->work.has_z0_prev = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NU; ++j)
            s->work.u[i][j] = s->work.du[i][j] = 0;
    s->work.has_plan = 0;
    s->work.qp_solved = 0;
    s->work.plan_simulated = 1;
    s->work.prepared = 0;
    s->work.mu_merit = 10;
    s->work.merit_mu = -1;
    s->work.lin_valid = 0;
    s->work.damping = 0;
    reset_stats(s);
    residual_weights(s);
    return 0;
}

/* Offset-free tracking: y_dist += dist_gain (y_meas - (y_model + y_dist)), y_model the model's output
 * from the previous z_0 (still in work.z0) with the inputs applied since (u_prev); one model evaluation, only when an
 * output has a gain. A non-finite measurement or prediction leaves that output's estimate alone. */
static void update_disturbance(nmpc_solver *s, const nmpc_real y_meas[NMPC_NY], const nmpc_real u_prev[NMPC_NU])
{
    nmpc_real du[NMPC_NU], zn[NMPC_NZ], y[NMPC_NY];
    int o, j, any = 0;
    for (o = 0; o < NMPC_NY; ++o)
        any |= s->dist_gain[o] > 0;
    if (!any || !s->work.has_z0_prev)
        return;
    for (j = 0; j < NMPC_NU; ++j)
        du[j] = u_prev[j] - s->work.z0[NMPC_IU + j];
    stage_eval(NULL, s->work.z0, du, zn, y, NULL, NULL, NULL, NULL, 0);
    for (o = 0; o < NMPC_NY; ++o) {
        const nmpc_real e = y_meas[o] - (y[o] + s->y_dist[o]);
        if (s->dist_gain[o] > 0 && is_finite(e))
            s->y_dist[o] += s->dist_gain[o] * e;
    }
}

void nmpc_solver_set_initial_state(nmpc_solver *s, const nmpc_real x[NMPC_NX],
                                       const nmpc_real y_prev[NMPC_NY], const nmpc_real u_prev[NMPC_NU])
{
    int i;
    update_disturbance(s, y_prev, u_prev);
    for (i = 0; i < NMPC_NX; ++i)
        s->work.z0[i] = x[i];
    for (i = 0; i < NMPC_NF; ++i)
        s->work.z0[NMPC_NX + i] = y_prev[fb_output[i]];
    for (i = 0; i < NMPC_NU; ++i)
        s->work.z0[NMPC_IU + i] = u_prev[i];
    s->work.has_z0_prev = 1;
}

void nmpc_solver_set_reference(nmpc_solver *s, int stage, const nmpc_real y_ref[NMPC_NY])
{
    int j;
    if (stage < 0 || stage > NMPC_N)
        return;
    for (j = 0; j < NMPC_NY; ++j)
        s->y_ref[stage][j] = y_ref[j];
}

void nmpc_solver_set_reference_all(nmpc_solver *s, const nmpc_real y_ref[NMPC_NY])
{
    int i;
    for (i = 0; i <= NMPC_N; ++i)
        nmpc_solver_set_reference(s, i, y_ref);
}

void nmpc_solver_set_input_reference(nmpc_solver *s, const nmpc_real u_ref[NMPC_NU])
{
    int j;
    for (j = 0; j < NMPC_NU; ++j)
        s->u_ref[j] = u_ref[j];
}

int nmpc_solver_set_output_weight(nmpc_solver *s, int output, nmpc_real w)
{
    if (output < 0 || output >= NMPC_NY || !(w >= 0))
        return -1;
    s->w_y[output] = w;
    return 0;
}

int nmpc_solver_set_input_weight(nmpc_solver *s, int input, nmpc_real w, nmpc_real w_rate)
{
    if (input < 0 || input >= NMPC_NU || !(w >= 0) || !(w_rate >= 0))
        return -1;
    s->w_u[input] = w;
    s->w_du[input] = w_rate;
    return 0;
}

int nmpc_solver_set_row_bounds(nmpc_solver *s, int row, nmpc_real lower, nmpc_real upper)
{
    if (row < 0 || row >= NMPC_NG || !(lower <= upper))
        return -1;
    if (row_has_lower[row])
        s->g_lower[row] = lower;
    if (row_has_upper[row])
        s->g_upper[row] = upper;
    return 0;
}

void nmpc_solver_get_control(const nmpc_solver *s, nmpc_real u0[NMPC_NU])
{
    int j;
    for (j = 0; j < NMPC_NU; ++j)
        u0[j] = s->work.u[0][j];
}

void nmpc_solver_get_plan(const nmpc_solver *s, nmpc_real u[][NMPC_NU], nmpc_real y[][NMPC_NY],
                              nmpc_real x[][NMPC_NX])
{
    nmpc_real z[NMPC_N + 1][NMPC_NZ], yy[NMPC_N][NMPC_NY], du[NMPC_NU];
    int i, j;
    for (j = 0; j < NMPC_NZ; ++j)
        z[0][j] = s->work.z[0][j];
    for (i = 0; i < NMPC_N; ++i) {
        if (s->work.plan_simulated || (y == NULL && x == NULL)) {
            for (j = 0; j < NMPC_NZ; ++j)
                z[i + 1][j] = s->work.z[i + 1][j];
            for (j = 0; j < NMPC_NY; ++j)
                yy[i][j] = s->work.y[i][j];
        } else { /* after an RTI feedback: the simulation of the plan, which feedback() left out */
            for (j = 0; j < NMPC_NU; ++j)
                du[j] = s->work.u[i][j] - (i == 0 ? z[0][NMPC_IU + j] : s->work.u[i - 1][j]);
            stage_eval(NULL, z[i], du, z[i + 1], yy[i], NULL, NULL, NULL, NULL, 0);
            add_disturbance(s, yy[i]);
        }
    }
    for (i = 0; i <= NMPC_N; ++i) {
        if (i < NMPC_N) {
            if (u != NULL)
                for (j = 0; j < NMPC_NU; ++j)
                    u[i][j] = s->work.u[i][j];
            if (y != NULL)
                for (j = 0; j < NMPC_NY; ++j)
                    y[i][j] = yy[i][j];
        }
        if (x != NULL)
            for (j = 0; j < NMPC_NX; ++j)
                x[i][j] = z[i][j];
    }
}

const nmpc_stats *nmpc_solver_get_stats(const nmpc_solver *s)
{
    return &s->stats;
}

const char *nmpc_status_string(int status)
{
    switch (status) {
    case NMPC_SUCCESS:
        return "SUCCESS";
    case NMPC_NAN_DETECTED:
        return "NAN_DETECTED";
    case NMPC_MAXITER:
        return "MAXITER";
    case NMPC_MINSTEP:
        return "MINSTEP";
    case NMPC_QP_FAILURE:
        return "QP_FAILURE";
    case NMPC_READY:
        return "READY";
    case NMPC_INFEASIBLE:
        return "INFEASIBLE";
    default:
        return "UNKNOWN";
    }
}
