/* nmpc_qp_condensed.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * Full condensing and a dense interior point for the OCP QP of nmpc_qp.h (NMPC_QP_METHOD ==
 * NMPC_QP_CONDENSED). Part of nmpc_qp.c.
 *
 *   1. condensing, once per QP: the dynamics give every state as an affine function of the inputs,
 *        dz_i = Gam_i U + gam_i,   U = (du_0, .., du_{N-1})  (NMPC_QP_NW = N NU unknowns);
 *      the unknowns V of the dense QP are either U or the cumulative input changes (v_0, .., v_{N-1}),
 *      v_i = du_0 + .. + du_i (U = M^-1 V, du_i = v_i - v_{i-1}), and the QP becomes
 *      min 1/2 V'Hc V + gc'V  s.t. the rows  lg - sl <= G V + gcon <= ug + su. Rows with one nonzero
 *      entry in V are simple bounds, which add to one diagonal entry of the Newton matrix instead of a
 *      dense rank-one term. In the cumulative V an input row (u_i = up_0 + v_i) is simple, in U only a
 *      rate row (du_i) is: prepare takes the choice with more simple rows, from G's zeros, so any QP
 *      data is solved correctly (ties: U, whose Hessian is the better conditioned);
 *   2. Mehrotra predictor-corrector on that dense QP, the same as the Riccati path (nmpc_qp_riccati.c) row for row:
 *      every inequality side gets a slack t >= 0 and a multiplier lam >= 0, a soft row's slack s its own
 *      multiplier; t, lam and s are eliminated row by row, which adds d G_r'G_r to Hc and h G_r to the
 *      gradient; the Newton system  (Hc + G' diag(d) G) dV = -rhs  has one Cholesky factorisation per
 *      iteration, shared by predictor and corrector;
 *   3. at the end the states follow from the dynamics and the dynamics multipliers pi from the adjoint
 *      recursion, so the solution has every field of the Riccati path.
 * Cost: condensing O(N^2 NZ^2 NU + N^3 NU^2 NZ), each iteration O(N^3 NU^2 NG) for the rows and
 * O(N^3 NU^3) for the factorisation: the method for short horizons (docs/performance.md, "The QP method").
 * Derivation: docs/formulation.md.
 */

#include "nmpc_condensing.c"

/* ---- residuals of the KKT conditions at the current iterate ----
 *   rV = Hc V + gc - sum_k sign_k lam_k G_r(k)'          (stationarity in V)
 *   rp_k = c_k + s_k - t_k                                (primal)
 *   rs_k = Z_k s_k + z_k - lam_k - lams_k                 (stationarity in a soft slack)
 * Returns mu = (sum t lam + sum s lams) / m over the m complementarity pairs. */
static nmpc_real ipm_residuals(nmpc_qp *qp, int *n_ineq)
{
    int k, a;
    const int ns = qp->condensing.n_sides, nsoft = qp->condensing.n_soft;
    nmpc_real comp = 0, rd = 0, rp = 0;
    dense_stationarity(qp, qp->ipm.rV);
    rows_times(qp, qp->condensing.V, 1);
    for (k = 0; k < ns; ++k) {
        const nmpc_real ck = qp->condensing.side_sign[k] * qp->condensing.gx[qp->condensing.side_row[k]] - qp->condensing.side_b[k];
        qp->ipm.rp[k] = ck + qp->condensing.side_s[k] - qp->ipm.t[k];
        rp = max_abs(rp, qp->ipm.rp[k]);
        comp += qp->ipm.t[k] * qp->condensing.side_lam[k];
    }
    for (k = 0; k < nsoft; ++k) {
        qp->ipm.rs[k] = qp->condensing.side_Z[k] * qp->condensing.side_s[k] + qp->condensing.side_z[k] - qp->condensing.side_lam[k] - qp->ipm.lams[k];
        rd = max_abs(rd, qp->ipm.rs[k]);
        comp += qp->condensing.side_s[k] * qp->ipm.lams[k];
    }
    for (a = 0; a < NMPC_QP_NW; ++a)
        rd = max_abs(rd, qp->ipm.rV[a]);
    qp->res_dual = rd;
    qp->res_primal = rp;
    qp->res_dynamics = 0; /* the states are eliminated: the dynamics hold exactly (see finish) */
    *n_ineq = ns + nsoft;
    qp->mu = *n_ineq > 0 ? comp / *n_ineq : 0;
    return qp->mu;
}

/* ---- 3. elimination of the inequality variables (the formulas of nmpc_qp_riccati.c, per side) ----
 * With a = sign G_r (the side's row), dd = lam / t:
 *   dt = a'dV + ds + rp,  dlam = -(rc + lam dt) / t,  ds = -(dd a'dV + e) / den (soft; 0 for hard),
 *   den = Z + dd + lams/s,  e = rs + rc/t + dd rp + rcs/s.
 * The side adds d_eff a a' (d_eff = dd (Z + lams/s) / den; dd for hard sides) to the Hessian and a h
 * (h = rc/t + dd rp - dd e / den; rc/t + dd rp for hard sides) to the gradient. t, s and lam are the
 * same for predictor and corrector: their reciprocals are taken once per iteration (weights()), so the
 * rest multiplies. The row weights (sum of d_eff over a row's sides) go to rowd. */
static void weights(nmpc_qp *qp)
{
    int k, a;
    const int ns = qp->condensing.n_sides, nsoft = qp->condensing.n_soft;
    for (k = 0; k < ns; ++k) {
        qp->ipm.it[k] = 1 / qp->ipm.t[k];
        qp->ipm.ilam[k] = 1 / qp->condensing.side_lam[k];
        qp->ipm.dd[k] = qp->condensing.side_lam[k] * qp->ipm.it[k];
        qp->ipm.deff[k] = qp->ipm.dd[k];
    }
    for (k = 0; k < nsoft; ++k) {
        const nmpc_real is = 1 / qp->condensing.side_s[k], dsl = qp->ipm.lams[k] * is;
        const nmpc_real iden = 1 / (qp->condensing.side_Z[k] + qp->ipm.dd[k] + dsl);
        qp->ipm.is[k] = is;
        qp->ipm.ilams[k] = 1 / qp->ipm.lams[k];
        qp->ipm.iden[k] = iden;
        qp->ipm.deff[k] = qp->ipm.dd[k] * (qp->condensing.side_Z[k] + dsl) * iden;
    }
    for (a = 0; a < NMPC_N * NMPC_NG; ++a)
        qp->ipm.rowd[a] = 0;
    for (k = 0; k < ns; ++k)
        qp->ipm.rowd[qp->condensing.side_row[k]] += qp->ipm.deff[k];
}

/* right-hand side of the Newton system: rhs = rV + sum_k sign_k h_k G_r(k)' */
static void eliminate(nmpc_qp *qp)
{
    int k, a;
    const int ns = qp->condensing.n_sides, nsoft = qp->condensing.n_soft;
    nmpc_real hrow[NMPC_N * NMPC_NG];
    for (k = 0; k < ns; ++k)
        qp->ipm.h[k] = qp->ipm.rc[k] * qp->ipm.it[k] + qp->ipm.dd[k] * qp->ipm.rp[k];
    for (k = 0; k < nsoft; ++k) {
        const nmpc_real e = qp->ipm.rs[k] + qp->ipm.h[k] + qp->ipm.rcs[k] * qp->ipm.is[k];
        qp->ipm.e[k] = e;
        qp->ipm.h[k] -= qp->ipm.dd[k] * e * qp->ipm.iden[k];
    }
    for (a = 0; a < NMPC_N * NMPC_NG; ++a)
        hrow[a] = 0;
    for (k = 0; k < ns; ++k)
        hrow[qp->condensing.side_row[k]] += qp->condensing.side_sign[k] * qp->ipm.h[k];
    for (a = 0; a < NMPC_QP_NW; ++a)
        qp->ipm.rhs[a] = qp->ipm.rV[a];
    rows_transpose_add(qp, hrow, qp->ipm.rhs);
}

/* Recover the inequality variables from dV and return the largest step in (0, 1] that keeps t, lam,
 * s, lams positive: alpha = min(1, tau x / -dx over dx < 0) = 1 / max(1, max -dx / (tau x)). With the
 * reciprocals of x from weights() this is a multiply and a max per variable, without branches (the
 * signs of dx are random: a branch per variable mispredicts). */
static nmpc_real recover(nmpc_qp *qp)
{
    int k;
    const int ns = qp->condensing.n_sides, nsoft = qp->condensing.n_soft;
    const nmpc_real itau = 1 / NMPC_QP_TAU;
    nmpc_real inv_alpha = 0, r;
    rows_times(qp, qp->ipm.dV, 0);
    for (k = 0; k < ns; ++k)
        qp->ipm.ad[k] = qp->condensing.side_sign[k] * qp->condensing.gx[qp->condensing.side_row[k]];
    for (k = 0; k < nsoft; ++k) {
        qp->ipm.ds[k] = -(qp->ipm.dd[k] * qp->ipm.ad[k] + qp->ipm.e[k]) * qp->ipm.iden[k];
        qp->ipm.dlams[k] = -(qp->ipm.rcs[k] + qp->ipm.lams[k] * qp->ipm.ds[k]) * qp->ipm.is[k];
        r = -qp->ipm.ds[k] * qp->ipm.is[k];
        inv_alpha = r > inv_alpha ? r : inv_alpha;
        r = -qp->ipm.dlams[k] * qp->ipm.ilams[k];
        inv_alpha = r > inv_alpha ? r : inv_alpha;
    }
    for (k = 0; k < ns; ++k) {
        qp->ipm.dt[k] = qp->ipm.ad[k] + qp->ipm.ds[k] + qp->ipm.rp[k];
        qp->ipm.dlam[k] = -(qp->ipm.rc[k] + qp->condensing.side_lam[k] * qp->ipm.dt[k]) * qp->ipm.it[k];
        r = -qp->ipm.dt[k] * qp->ipm.it[k];
        inv_alpha = r > inv_alpha ? r : inv_alpha;
        r = -qp->ipm.dlam[k] * qp->ipm.ilam[k];
        inv_alpha = r > inv_alpha ? r : inv_alpha;
    }
    return 1 / (inv_alpha * itau > 1 ? inv_alpha * itau : 1);
}

/* complementarity targets: rc = t lam + (second-order term) - sigma mu, rcs likewise for s lams */
static void ipm_set_rc(nmpc_qp *qp, nmpc_real sigma_mu, int corrector)
{
    int k;
    const int ns = qp->condensing.n_sides, nsoft = qp->condensing.n_soft;
    for (k = 0; k < ns; ++k)
        qp->ipm.rc[k] = qp->ipm.t[k] * qp->condensing.side_lam[k] - sigma_mu + (corrector ? qp->ipm.dt[k] * qp->ipm.dlam[k] : (nmpc_real)0);
    for (k = 0; k < nsoft; ++k)
        qp->ipm.rcs[k] = qp->condensing.side_s[k] * qp->ipm.lams[k] - sigma_mu + (corrector ? qp->ipm.ds[k] * qp->ipm.dlams[k] : (nmpc_real)0);
}

/* complementarity after a step alpha along the current direction */
static nmpc_real ipm_mu_after(const nmpc_qp *qp, nmpc_real alpha, int m)
{
    int k;
    nmpc_real sum = 0;
    for (k = 0; k < qp->condensing.n_sides; ++k)
        sum += (qp->ipm.t[k] + alpha * qp->ipm.dt[k]) * (qp->condensing.side_lam[k] + alpha * qp->ipm.dlam[k]);
    for (k = 0; k < qp->condensing.n_soft; ++k)
        sum += (qp->condensing.side_s[k] + alpha * qp->ipm.ds[k]) * (qp->ipm.lams[k] + alpha * qp->ipm.dlams[k]);
    return m > 0 ? sum / m : 0;
}

static void ipm_take_step(nmpc_qp *qp, nmpc_real alpha)
{
    int a, k;
    for (a = 0; a < NMPC_QP_NW; ++a)
        qp->condensing.V[a] += alpha * qp->ipm.dV[a];
    for (k = 0; k < qp->condensing.n_sides; ++k) {
        qp->ipm.t[k] += alpha * qp->ipm.dt[k];
        qp->condensing.side_lam[k] += alpha * qp->ipm.dlam[k];
    }
    for (k = 0; k < qp->condensing.n_soft; ++k) {
        qp->condensing.side_s[k] += alpha * qp->ipm.ds[k];
        qp->ipm.lams[k] += alpha * qp->ipm.dlams[k];
    }
}

/* Start: V = 0, i.e. du = 0 (the states then follow the free response gam_i).
 * Cold (warm_start = 0): slacks t at max(1, margin) (the margin of a soft side counts its slack s = 1),
 * multipliers 1.
 * Warm (warm_start = 1): the multipliers and soft slacks are those found in lam_lg, lam_ug, sl, su (the
 * previous solve's, or the caller's), the soft slacks' multipliers those that make their stationarity
 * hold (lams = Z s + z - lam), and t the margin at V = 0 plus s; every one floored at
 * NMPC_QP_WARM_FLOOR, so the start is strictly interior whatever those fields hold (a NaN fails
 * the comparison and takes the floor too). */
static nmpc_real at_least(nmpc_real x, nmpc_real floor)
{
    return x > floor ? x : floor;
}

static void ipm_start(nmpc_qp *qp)
{
    int a, k;
    const nmpc_real floor = NMPC_QP_WARM_FLOOR;
    condense_vectors(qp);
    sides(qp);
    for (a = 0; a < NMPC_QP_NW; ++a)
        qp->condensing.V[a] = qp->ipm.dV[a] = 0;
    for (k = 0; k < NMPC_QP_NS; ++k) {
        qp->ipm.ds[k] = qp->ipm.dlams[k] = qp->ipm.dt[k] = qp->ipm.dlam[k] = 0;
        if (!qp->warm_start || k >= qp->condensing.n_soft)
            qp->condensing.side_s[k] = qp->ipm.lams[k] = 0;
    }
    for (k = 0; k < qp->condensing.n_sides; ++k) {
        const int r = qp->condensing.side_row[k], i = r / NMPC_NG, j = r % NMPC_NG;
        const nmpc_real margin = qp->condensing.side_sign[k] * qp->condensing.gcon[i][j] - qp->condensing.side_b[k];
        if (!qp->warm_start) {
            const int soft = k < qp->condensing.n_soft;
            qp->ipm.t[k] = at_least(margin + (soft ? 1 : 0), 1);
            qp->condensing.side_lam[k] = 1;
            if (soft)
                qp->condensing.side_s[k] = qp->ipm.lams[k] = 1;
            continue;
        }
        qp->condensing.side_lam[k] = at_least(qp->condensing.side_sign[k] > 0 ? qp->lam_lg[i][j] : qp->lam_ug[i][j], floor);
        if (k < qp->condensing.n_soft) {
            const nmpc_real s = at_least(qp->condensing.side_sign[k] > 0 ? qp->sl[i][j] : qp->su[i][j], floor);
            qp->condensing.side_s[k] = s;
            qp->ipm.lams[k] = at_least(qp->condensing.side_Z[k] * s + qp->condensing.side_z[k] - qp->condensing.side_lam[k], floor);
            qp->ipm.t[k] = at_least(margin + s, floor);
        } else {
            qp->ipm.t[k] = at_least(margin, floor);
        }
    }
}

/* Factorises the Newton matrix Hc + G' diag(rowd) G (once per iteration).
 * Near the solution the weights of active rows reach 1e12 and more. Added to Hc explicitly, their
 * rounding error (1e-16 of d G_r'G_r) swamps Hc itself and the factorisation breaks down; so only rows
 * with d <= NMPC_QP_DSPLIT are added explicitly, and each heavier row enters as a rank-one update of
 * the Cholesky factor by orthogonal transformations (L L' + x x', x = sqrt(d) G_r'), which is backward
 * stable in x: the square-root form of the Riccati path (nmpc_qp_riccati.c), here for the few active rows. */
#define NMPC_HH_DIM NMPC_QP_NW
#include "nmpc_householder.c"
#undef NMPC_HH_DIM

/* the barrier weights of the iterate, and the factorisation of the Newton matrix (nmpc_ipm_core.c) */
static int ipm_factorize(nmpc_qp *qp)
{
    int a, c, k, nh = 0;
    nmpc_real (*X)[NMPC_QP_NW] = qp->ipm.Xh; /* the heavy rows (in the struct: N^2-sized, too big for a stack) */
    weights(qp);
    for (a = 0; a < NMPC_QP_NW; ++a)
        for (c = 0; c <= a; ++c)
            qp->ipm.Lc[a][c] = qp->condensing.Hc[a][c];
    for (k = 0; k < qp->condensing.n_dense; ++k) {
        const int r = qp->condensing.dense_row[k];
        const nmpc_real d = qp->ipm.rowd[r], *g = qp->condensing.G[r / NMPC_NG][r % NMPC_NG];
        if (d != 0 && d <= NMPC_QP_DSPLIT)
            for (a = 0; a < NMPC_QP_NCOL(r / NMPC_NG); ++a) {
                const nmpc_real ga = d * g[a];
                for (c = 0; c <= a; ++c)
                    qp->ipm.Lc[a][c] += ga * g[c];
            }
    }
    /* a simple row adds to one diagonal entry, at any weight: a large pivot is harmless */
    for (k = 0; k < qp->condensing.n_simple; ++k)
        qp->ipm.Lc[qp->condensing.simple_col[k]][qp->condensing.simple_col[k]] += qp->ipm.rowd[qp->condensing.simple_row[k]] * qp->condensing.simple_coef[k] * qp->condensing.simple_coef[k];
    if (!cholesky(qp->ipm.Lc))
        return 0;
    /* the heavy rows: L L' + X'X, X = the rows sqrt(d) G_r (one Householder reflection per column for
     * all of them, not a chain of Givens rotations per row and column) */
    for (k = 0; k < qp->condensing.n_dense; ++k) {
        const int r = qp->condensing.dense_row[k];
        const nmpc_real d = qp->ipm.rowd[r], *g = qp->condensing.G[r / NMPC_NG][r % NMPC_NG];
        nmpc_real sd;
        if (!(d > NMPC_QP_DSPLIT))
            continue;
        if (!(d - d == 0))
            return 0;
        sd = NMPC_SQRT(d);
        for (a = 0; a < NMPC_QP_NW; ++a)
            X[nh][a] = sd * g[a];
        ++nh;
    }
    householder_update(qp->ipm.Lc, X, nh, NMPC_QP_NW);
    /* the reciprocal diagonal, for the two solves of the iteration */
    for (a = 0; a < NMPC_QP_NW; ++a)
        qp->ipm.iLd[a] = 1 / qp->ipm.Lc[a][a];
    return 1;
}

/* dV = -(L L')^{-1} rhs: forward by rows, backward by columns (both along contiguous rows of L) */
static void newton_solve(nmpc_qp *qp)
{
    int a, c;
    for (a = 0; a < NMPC_QP_NW; ++a) {
        nmpc_real s = -qp->ipm.rhs[a];
        for (c = 0; c < a; ++c)
            s -= qp->ipm.Lc[a][c] * qp->ipm.dV[c];
        qp->ipm.dV[a] = s * qp->ipm.iLd[a];
    }
    for (a = NMPC_QP_NW - 1; a >= 0; --a) {
        const nmpc_real x = qp->ipm.dV[a] * qp->ipm.iLd[a];
        qp->ipm.dV[a] = x;
        for (c = 0; c < a; ++c)
            qp->ipm.dV[c] -= qp->ipm.Lc[a][c] * x;
    }
}

/* largest multiplier: grows without bound on an infeasible problem */
static nmpc_real ipm_lam_max(const nmpc_qp *qp)
{
    int k;
    nmpc_real m = 0;
    for (k = 0; k < qp->condensing.n_sides; ++k)
        if (qp->condensing.side_lam[k] > m)
            m = qp->condensing.side_lam[k];
    return m;
}

void nmpc_qp_prepare(nmpc_qp *qp)
{
    condense_matrices(qp);
}

/* ---- the interior-point core's operations (nmpc_ipm_core.c) ---- */

static nmpc_real ipm_direction(nmpc_qp *qp)
{
    eliminate(qp);
    newton_solve(qp);
    return recover(qp);
}

static void ipm_finish(nmpc_qp *qp, int failed)
{
    finish(qp, failed);
}

static int ipm_iterate_arrays(nmpc_qp *qp, nmpc_real *x[], nmpc_real *best[], int n[])
{
    nmpc_qp_condensing_ws *c = &qp->condensing;
    nmpc_qp_dense_ipm_ws *w = &qp->ipm;
    int v;
    x[0] = c->V;
    best[0] = w->best_V;
    n[0] = NMPC_QP_NW;
    x[1] = w->t;
    x[2] = c->side_lam;
    x[3] = c->side_s;
    x[4] = w->lams;
    for (v = 1; v < 5; ++v) {
        best[v] = w->best_sides[v - 1];
        n[v] = c->n_sides;
    }
    return 5;
}

#include "nmpc_ipm_core.c"

int nmpc_qp_solve_prepared(nmpc_qp *qp)
{
    return ipm_solve(qp);
}
