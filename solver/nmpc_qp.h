/* nmpc_qp.h - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The OCP QP of one SQP iteration and its solver (docs/formulation.md, "The QP"):
 *   min  sum_i 1/2 [dz;du]' [Q S'; S R] [dz;du] + [q;r]'[dz;du]  + 1/2 dz_N' Q_N dz_N + q_N' dz_N
 *        + sum over soft rows (zl sl + 1/2 Zl sl^2 + zu su + 1/2 Zu su^2)
 *   s.t. dz_0 = dz0,  dz_{i+1} = A_i dz_i + B_i du_i + b_i,
 *        lg_i - sl <= C_i dz_i + D_i du_i <= ug_i + su  (sides and softness per row), sl, su >= 0.
 * Solved by the method NMPC_QP_METHOD selects: a Riccati-based interior point (nmpc_qp_riccati.c), or
 * full condensing (nmpc_condensing.c) with a dense interior point (nmpc_qp_condensed.c) or a dual
 * active set (nmpc_qp_active_set.c). The data and the solution are the same for all; each method has
 * its own workspace member.
 *
 * This body is included by a generated <name>_qp.h between nmpc_names.h and nmpc_names_end.h, which give
 * every name below the spec's prefix; it has no include guard of its own. Sizes are compile-time
 * constants; all memory is in the struct.
 */
#include "nmpc_defs.h"

#ifdef __cplusplus
extern "C" {
#endif

/* QP status codes (the SQP maps them to its own) */
typedef enum {
    NMPC_QP_SUCCESS = 0,
    NMPC_QP_MAXITER = 1,
    NMPC_QP_NAN = 2,
    NMPC_QP_INFEASIBLE = 3,
    NMPC_QP_FACTORIZATION = 4,
    NMPC_QP_STALLED = 5 /* interior points: mu at its target, primal met, dual residual no longer falling */
} nmpc_qp_status;

#if NMPC_QP_METHOD == NMPC_QP_RICCATI
/* Riccati interior point: the rows' inequality variables, the elimination's terms, the Newton
 * direction and the Riccati factorisation (nmpc_qp_riccati.c) */
typedef struct {
    nmpc_real t_lg[NMPC_N][NMPC_NG], t_ug[NMPC_N][NMPC_NG];     /* inequality slacks */
    nmpc_real lam_sl[NMPC_N][NMPC_NG], lam_su[NMPC_N][NMPC_NG]; /* multipliers of sl, su >= 0 */
    nmpc_real d_lg[NMPC_N][NMPC_NG], d_ug[NMPC_N][NMPC_NG];     /* lambda / t after slack elimination */
    nmpc_real h_lg[NMPC_N][NMPC_NG], h_ug[NMPC_N][NMPC_NG];     /* constant parts of the eliminated rows */
    nmpc_real rc_lg[NMPC_N][NMPC_NG], rc_ug[NMPC_N][NMPC_NG], rc_sl[NMPC_N][NMPC_NG], rc_su[NMPC_N][NMPC_NG];
    nmpc_real rp_lg[NMPC_N][NMPC_NG], rp_ug[NMPC_N][NMPC_NG], rs_l[NMPC_N][NMPC_NG], rs_u[NMPC_N][NMPC_NG];
    nmpc_real dt_lg[NMPC_N][NMPC_NG], dt_ug[NMPC_N][NMPC_NG], dlam_lg[NMPC_N][NMPC_NG], dlam_ug[NMPC_N][NMPC_NG];
    nmpc_real dsl[NMPC_N][NMPC_NG], dsu[NMPC_N][NMPC_NG], dlam_sl[NMPC_N][NMPC_NG], dlam_su[NMPC_N][NMPC_NG];
    /* reciprocals of one iteration (t, s and lam are the same for predictor and corrector): 1/t, 1/s,
     * 1/den of the soft-slack elimination, and its constant e */
    nmpc_real it_lg[NMPC_N][NMPC_NG], it_ug[NMPC_N][NMPC_NG], is_l[NMPC_N][NMPC_NG], is_u[NMPC_N][NMPC_NG];
    nmpc_real iden_l[NMPC_N][NMPC_NG], iden_u[NMPC_N][NMPC_NG], e_l[NMPC_N][NMPC_NG], e_u[NMPC_N][NMPC_NG];
    nmpc_real rd_z[NMPC_N + 1][NMPC_NZ], rd_u[NMPC_N][NMPC_NU], r_dyn[NMPC_N][NMPC_NZ];
    /* search direction */
    nmpc_real ddz[NMPC_N + 1][NMPC_NZ], ddu[NMPC_N][NMPC_NU], pi_new[NMPC_N][NMPC_NZ];
    /* the best iterate's variables (nmpc_ipm_core.c): dz, du, pi and the rows' t_lg, lam_lg, t_ug,
     * lam_ug, sl, lam_sl, su, lam_su */
    nmpc_real best_dz[NMPC_N + 1][NMPC_NZ], best_du[NMPC_N][NMPC_NU], best_pi[NMPC_N][NMPC_NZ];
    nmpc_real best_rows[8][NMPC_N][NMPC_NG];
    /* Riccati factorisation (depends on the barrier weights only; reused by predictor and corrector):
     * the upper Cholesky factor R_i of stage i's Newton matrix M_i = R_i'R_i, ordered [du; dz]; its
     * trailing NZ x NZ block is the factor of P_i (Rm[N]: that of P_N = Q_N only, once per solve; qn_ok:
     * it is finite); iRd: 1 / its diagonal */
    nmpc_real Rm[NMPC_N + 1][NMPC_QP_NM][NMPC_QP_NM];
    int qn_ok;
    nmpc_real iRd[NMPC_N][NMPC_QP_NM];
    nmpc_real P[NMPC_N + 1][NMPC_NZ][NMPC_NZ]; /* P_i = Rzz'Rzz, symmetric (the LQ solve's products) */
    int du_struct; /* 1: B_i = A_i's up columns and A_i's up rows unit rows, every stage (nmpc_qp_riccati.c) */
    nmpc_real BAt[NMPC_N][NMPC_QP_NM][NMPC_NZ]; /* [B A]' (once per solve): A dz + B du along its rows */
    nmpc_real CDt[NMPC_N][NMPC_QP_NM][NMPC_NG]; /* [C D]' (once per solve): the row values along its rows */
    nmpc_real gz[NMPC_N + 1][NMPC_NZ], gu[NMPC_N][NMPC_NU]; /* LQ gradients of one solve */
    nmpc_real rd_z0[NMPC_N + 1][NMPC_NZ], rd_u0[NMPC_N][NMPC_NU]; /* dual residuals without the dynamics' multipliers */
    nmpc_real p[NMPC_N + 1][NMPC_NZ], l[NMPC_N][NMPC_NU];
} nmpc_qp_riccati_ws;
#else
/* Full condensing, shared by the dense methods (nmpc_condensing.c): dz_i = Gam_i U + gam_i with
 * U = (du_0, .., du_{N-1}); the unknowns of the dense QP are V = U or its cumulative
 * v_i = du_0 + .. + du_i */
typedef struct {
    nmpc_real Gam[NMPC_N + 1][NMPC_NZ][NMPC_QP_NW], gam[NMPC_N + 1][NMPC_NZ];
    nmpc_real Hc[NMPC_QP_NW][NMPC_QP_NW], gc[NMPC_QP_NW];          /* condensed cost in V (symmetric) */
    nmpc_real G[NMPC_N][NMPC_NG][NMPC_QP_NW], gcon[NMPC_N][NMPC_NG]; /* rows = G V + gcon */
    int cumulative; /* 1: V is the cumulative (v_i = du_0 + .. + du_i), 0: V = U (chosen in prepare) */
    /* the rows (index i NG + j) by kind: dense, or simple (one nonzero entry of G: coefficient and column) */
    int n_dense, dense_row[NMPC_N * NMPC_NG], n_simple, simple_row[NMPC_N * NMPC_NG], simple_col[NMPC_N * NMPC_NG];
    nmpc_real simple_coef[NMPC_N * NMPC_NG];
    /* the inequality sides, soft ones first (nmpc_condensing.c, "the inequality sides"): row, sign,
     * bound, soft penalty; their multipliers and soft slacks */
    int n_sides, n_soft, side_row[NMPC_QP_NS];
    nmpc_real side_sign[NMPC_QP_NS], side_b[NMPC_QP_NS], side_Z[NMPC_QP_NS], side_z[NMPC_QP_NS];
    nmpc_real side_lam[NMPC_QP_NS], side_s[NMPC_QP_NS];
    nmpc_real V[NMPC_QP_NW];
    nmpc_real gx[NMPC_N * NMPC_NG], roww[NMPC_N * NMPC_NG]; /* per row: G x, G' weights */
} nmpc_qp_condensing_ws;
#endif

#if NMPC_QP_METHOD == NMPC_QP_CONDENSED
/* dense interior point (nmpc_qp_condensed.c): the Cholesky factor of the Newton matrix, the step; the
 * sides' slacks t, the soft slacks' multipliers lams, steps, residuals and the per-iteration terms of
 * the elimination */
typedef struct {
    nmpc_real Lc[NMPC_QP_NW][NMPC_QP_NW];       /* Cholesky factor of Hc + G' diag(rowd) G (one per iteration) */
    nmpc_real iLd[NMPC_QP_NW];                  /* 1 / its diagonal */
    nmpc_real Xh[NMPC_N * NMPC_NG][NMPC_QP_NW]; /* the heavy rows sqrt(d) G_r of one factorisation */
    nmpc_real dV[NMPC_QP_NW], rV[NMPC_QP_NW], rhs[NMPC_QP_NW];
    nmpc_real t[NMPC_QP_NS], lams[NMPC_QP_NS];
    nmpc_real dt[NMPC_QP_NS], dlam[NMPC_QP_NS], ds[NMPC_QP_NS], dlams[NMPC_QP_NS];
    nmpc_real rp[NMPC_QP_NS], rs[NMPC_QP_NS], rc[NMPC_QP_NS], rcs[NMPC_QP_NS];
    nmpc_real it[NMPC_QP_NS], is[NMPC_QP_NS], ilam[NMPC_QP_NS], ilams[NMPC_QP_NS]; /* 1/t, 1/s, 1/lam, 1/lams */
    nmpc_real dd[NMPC_QP_NS], deff[NMPC_QP_NS], iden[NMPC_QP_NS];
    nmpc_real e[NMPC_QP_NS], h[NMPC_QP_NS], ad[NMPC_QP_NS];
    nmpc_real rowd[NMPC_N * NMPC_NG]; /* per row: Newton weights */
    /* the best iterate's variables (nmpc_ipm_core.c): V, t, lam, s, lams */
    nmpc_real best_V[NMPC_QP_NW], best_sides[4][NMPC_QP_NS];
} nmpc_qp_dense_ipm_ws;
#endif

#if NMPC_QP_METHOD == NMPC_QP_ACTIVE_SET
/* dual active set (nmpc_qp_active_set.c) on x = [V; soft slacks], NMPC_QP_NX unknowns at most: the
 * Cholesky factor of Hc, J = L^-T Q and the triangular R of the active normals (L^-1 N = Q [R; 0]),
 * the active constraints (ids: side k, or n_sides + k for the bound s_k >= 0) and their multipliers,
 * the step's parts Jn = J'n, zstep (primal) and rstep (dual) */
typedef struct {
    nmpc_real Lc[NMPC_QP_NW][NMPC_QP_NW], Linv[NMPC_QP_NW][NMPC_QP_NW]; /* L L' = Hc, L^-1 (prepare) */
    int hessian_ok;
    nmpc_real Jc[NMPC_QP_NX][NMPC_QP_NX], Rc[NMPC_QP_NX][NMPC_QP_NX]; /* by columns: Jc[c] = J e_c */
    nmpc_real unknowns[NMPC_QP_NX], multipliers[NMPC_QP_NX], Jn[NMPC_QP_NX], zstep[NMPC_QP_NX], rstep[NMPC_QP_NX];
    int n_x, n_active, active[NMPC_QP_NX];
    int slack_var[NMPC_QP_NS]; /* soft side k's slack: its index in x, or -1 while fixed at 0 */
    unsigned char is_active[2 * NMPC_QP_NS];
} nmpc_qp_active_set_ws;
#else
/* the interior points' best iterate within the band the SQP accepts, what an unconverged solve
 * returns (nmpc_ipm_core.c): its score (worst residual over its tolerance; < 0: none yet) and its
 * res_dual, res_primal, res_dynamics, mu; the variables are in the method's workspace */
typedef struct {
    nmpc_real score, res[4];
} nmpc_qp_best_iterate;
#endif

typedef struct {
    /* ---- data, filled by the caller ---- */
    nmpc_real A[NMPC_N][NMPC_NZ][NMPC_NZ], B[NMPC_N][NMPC_NZ][NMPC_NU], b[NMPC_N][NMPC_NZ];
    nmpc_real Q[NMPC_N + 1][NMPC_NZ][NMPC_NZ], S[NMPC_N][NMPC_NU][NMPC_NZ], R[NMPC_N][NMPC_NU][NMPC_NU];
    nmpc_real q[NMPC_N + 1][NMPC_NZ], r[NMPC_N][NMPC_NU];
    nmpc_real C[NMPC_N][NMPC_NG][NMPC_NZ], D[NMPC_N][NMPC_NG][NMPC_NU];
    nmpc_real lg[NMPC_N][NMPC_NG], ug[NMPC_N][NMPC_NG];
    unsigned char has_lg[NMPC_N][NMPC_NG], has_ug[NMPC_N][NMPC_NG], soft[NMPC_N][NMPC_NG];
    nmpc_real zl[NMPC_N][NMPC_NG], zu[NMPC_N][NMPC_NG], Zl[NMPC_N][NMPC_NG], Zu[NMPC_N][NMPC_NG];
    nmpc_real dz0[NMPC_NZ];
    /* The stage Hessians: hessian_factor = 0 (a zeroed struct): Q, S, R above. hessian_factor = 1: as a
     * low-rank factor plus a sparse remainder instead, which is how a Gauss-Newton Hessian comes,
     *   [Q_i S_i'; S_i R_i] = [Lz_i Lu_i]'[Lz_i Lu_i] + [diag(Qd_i) Sd_i'; Sd_i Rd_i],   Q_N = Lz_N'Lz_N + diag(Qd_N),
     * with NMPC_QP_NL rows; Rd symmetric (the condensing reads its lower triangle). The condensed
     * methods then never read Q, S, R, and condense with NL-row products where Q has NZ rows; the
     * Riccati method fills Q, S, R from the factor at the start of each solve (they are its workspace
     * then). The condensing skips zero rows of Lz and zero entries of Qd and Sd. */
    int hessian_factor;
    nmpc_real Lz[NMPC_N + 1][NMPC_QP_NL][NMPC_NZ], Lu[NMPC_N][NMPC_QP_NL][NMPC_NU];
    nmpc_real Qd[NMPC_N + 1][NMPC_NZ], Sd[NMPC_N][NMPC_NU][NMPC_NZ], Rd[NMPC_N][NMPC_NU][NMPC_NU];
    int max_iterations;
    nmpc_real tolerance;
    /* the interior-point methods stop when the residuals are within tolerance and the complementarity
     * gap mu within min(tolerance, complementarity_tolerance); 0 (a zeroed struct): tolerance. A
     * solution's error in a direction of little curvature next to a bound is about mu / lambda, and mu
     * has no rounding floor like the residuals (docs/formulation.md). The active set ignores it. */
    nmpc_real complementarity_tolerance;
    /* 0: cold start. 1: start from the multipliers lam_lg, lam_ug and soft slacks sl, su that the struct
     * holds (the last solve's, or the caller's), floored at 0.1; the primal start is du = 0 either way.
     * The active-set method instead hot-starts from the constraints active at the end of the last solve
     * (its workspace's active[], n_active, slack_var[]), if their equality-constrained minimum is dual
     * feasible */
    int warm_start;
    /* 1: leave pi (the dynamics multipliers) unchanged. The SQP never reads them, and in the condensed
     * methods they cost an adjoint recursion over the stages after the solve; the Riccati method gets
     * them from its own recursion and ignores this. 0 (a zeroed struct): pi is computed. */
    int skip_dynamics_multipliers;

    /* ---- solution ---- */
    nmpc_real dz[NMPC_N + 1][NMPC_NZ], du[NMPC_N][NMPC_NU];
    nmpc_real pi[NMPC_N][NMPC_NZ];                              /* dynamics multipliers */
    nmpc_real lam_lg[NMPC_N][NMPC_NG], lam_ug[NMPC_N][NMPC_NG]; /* >= 0 */
    nmpc_real sl[NMPC_N][NMPC_NG], su[NMPC_N][NMPC_NG];         /* soft slacks (0 on hard rows) */
    int iterations;
    nmpc_real res_dual, res_primal, res_dynamics, mu;

    /* ---- workspace of the method ---- */
#if NMPC_QP_METHOD == NMPC_QP_RICCATI
    nmpc_qp_riccati_ws riccati;
#else
    nmpc_qp_condensing_ws condensing;
#endif
#if NMPC_QP_METHOD == NMPC_QP_CONDENSED
    nmpc_qp_dense_ipm_ws ipm;
#endif
#if NMPC_QP_METHOD == NMPC_QP_ACTIVE_SET
    nmpc_qp_active_set_ws active_set;
#else
    nmpc_qp_best_iterate best;
#endif
} nmpc_qp;

/* Solves the QP in place; returns a nmpc_qp_status. Reads only the data part and writes the solution
 * and workspace. Deterministic; no allocation. */
int nmpc_qp_solve(nmpc_qp *qp);

/* The same in two parts, for real-time iterations: nmpc_qp_prepare reads only the matrices A, B, C, D
 * and the Hessian (Q, S, R or the factor; the condensed methods condense them; the Riccati method has
 * nothing to do), and nmpc_qp_solve_prepared then solves with the current vectors and bounds (dz0, b,
 * q, r, lg, ug, has_lg, has_ug, soft, zl, zu, Zl, Zu, max_iterations, tolerance,
 * complementarity_tolerance, warm_start), which may change in between. nmpc_qp_solve(qp) is
 * nmpc_qp_prepare(qp) followed by nmpc_qp_solve_prepared(qp). */
void nmpc_qp_prepare(nmpc_qp *qp);
int nmpc_qp_solve_prepared(nmpc_qp *qp);

/* [hz; hu] = [Q_i S_i'; S_i R_i] [dz; du] in the form the struct holds (hessian_factor); at i = N,
 * hz = Q_N dz and du, hu are not used */
void nmpc_qp_hessian_times(const nmpc_qp *qp, int i, const nmpc_real dz[NMPC_NZ], const nmpc_real du[NMPC_NU],
                           nmpc_real hz[NMPC_NZ], nmpc_real hu[NMPC_NU]);

/* the name of a nmpc_qp_status ("SUCCESS", ...); "UNKNOWN" for any other value */
const char *nmpc_qp_status_string(int status);

#ifdef __cplusplus
}
#endif
