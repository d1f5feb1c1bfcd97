/* nmpc_qp_active_set.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * Full condensing and a dual active-set method for the OCP QP of nmpc_qp.h (NMPC_QP_METHOD ==
 * NMPC_QP_ACTIVE_SET). Part of nmpc_qp.c.
 *
 * Goldfarb and Idnani's dual method:
 *   1. condensing, as for the condensed interior-point method: min 1/2 V'Hc V + gc'V over the dense
 *      unknowns V, each inequality side k a row  c_k(V) = sign_k (G_r V + gcon_r) - b_k >= -s_k;
 *   2. a soft side's slack s_k >= 0 (cost 1/2 Z_k s_k^2 + z_k s_k, Z_k > 0: checked) starts fixed at its
 *      bound, where it is no unknown; it becomes one (x = [V; the free slacks]) only when the side's
 *      multiplier passes the linear penalty z_k, i.e. when the bound's multiplier z_k - lam_k reaches 0;
 *   3. the dual method starts at the unconstrained minimum V = -Hc^-1 gc (dual feasible) and
 *      repeatedly takes the most violated side p: it steps along the primal direction that keeps the
 *      active constraints and raises p's multiplier, stopping where an active multiplier reaches 0
 *      (that constraint is dropped) or a slack is freed, until p holds; then the next. Each change
 *      updates J = L^-T Q and the triangle R of the active normals (L^-1 N = Q [R; 0], H = L L') by
 *      Givens rotations: O(NX^2) per change, no refactorisation. L and L^-1 of Hc come from prepare;
 *   4. the solution has the fields of the other methods: du and dz from V, multipliers lam_lg/lam_ug of
 *      the active sides (0 elsewhere), the soft slacks sl/su, pi from the adjoint recursion.
 * The solution is exact up to rounding (no barrier): res_primal <= tolerance, the active sides met to
 * rounding, mu the complementarity left by it. Iterations count the active-set changes (and the
 * constraints a hot start adds); warm_start = 1 hot-starts from the last solve's active set (SQP
 * iterations 2 and 3). The method suits short horizons with few active rows.
 * Derivation: docs/formulation.md ("The dual active-set method").
 */

#include "nmpc_condensing.c"

/* ||d2|| below this fraction of ||d|| (compared squared): the new normal lies in the span of the
 * active ones, so there is no primal step (about 1e4 units of rounding of the precision) */
#if NMPC_REAL_IS_FLOAT
#define NMPC_QP_DEPENDENT ((nmpc_real)1e-6)
#else
#define NMPC_QP_DEPENDENT ((nmpc_real)1e-22)
#endif

/* the plane rotation (c, s) with c a + s b = hypot(a, b), -s a + c b = 0; returns hypot(a, b) */
static nmpc_real givens(nmpc_real a, nmpc_real b, nmpc_real *c, nmpc_real *s)
{
    const nmpc_real h = NMPC_SQRT(a * a + b * b);
    if (h == 0) {
        *c = 1;
        *s = 0;
        return 0;
    }
    *c = a / h;
    *s = b / h;
    return h;
}

/* columns i and j of J rotated by (c, s), as the entries i, j of J'n are (J is kept by columns,
 * Jc[c] = column c: rotations and the primal step run along contiguous columns) */
static void rotate_pair(nmpc_qp *qp, int i, int j, nmpc_real c, nmpc_real s)
{
    int a;
    nmpc_real *x = qp->active_set.Jc[i], *y = qp->active_set.Jc[j];
    for (a = 0; a < qp->active_set.n_x; ++a) {
        const nmpc_real p = x[a], r = y[a];
        x[a] = c * p + s * r;
        y[a] = -s * p + c * r;
    }
}

/* The value of constraint id at x: side k (id < n_sides) c_k + s_k (with s_k if its slack is free), or
 * the slack s_k of soft side k (id = n_sides + k; 0 while it is fixed). Needs gx = G V + gcon. */
static nmpc_real constraint_value(const nmpc_qp *qp, int id)
{
    const int k = id >= qp->condensing.n_sides ? id - qp->condensing.n_sides : id;
    const nmpc_real s = k < qp->condensing.n_soft && qp->active_set.slack_var[k] >= 0 ? qp->active_set.unknowns[qp->active_set.slack_var[k]] : (nmpc_real)0;
    if (id >= qp->condensing.n_sides)
        return s;
    return qp->condensing.side_sign[id] * qp->condensing.gx[qp->condensing.side_row[id]] - qp->condensing.side_b[id] + s;
}

/* Once per prepare (Hc only): L L' = Hc and L^-1 by rows (Linv[c] = row c of L^-1 = column c of L^-T),
 * forward substitution on the unit vectors. hessian_ok = 0 if Hc is not positive definite. */
static void factor_hessian(nmpc_qp *qp)
{
    int a, c, e;
    for (a = 0; a < NMPC_QP_NW; ++a)
        for (c = 0; c <= a; ++c)
            qp->active_set.Lc[a][c] = qp->condensing.Hc[a][c];
    qp->active_set.hessian_ok = cholesky(qp->active_set.Lc);
    for (c = 0; c < NMPC_QP_NW; ++c)
        for (a = 0; a < NMPC_QP_NW; ++a) {
            nmpc_real s = c == a ? (nmpc_real)1 : (nmpc_real)0;
            for (e = a; e < c; ++e)
                s -= qp->active_set.Lc[c][e] * qp->active_set.Linv[e][a];
            qp->active_set.Linv[c][a] = a <= c ? s / qp->active_set.Lc[c][c] : (nmpc_real)0;
        }
}

/* The start: x = V = -Hc^-1 gc, no constraint active, every soft slack fixed at its bound s = 0 (not
 * an unknown yet: the bound's multiplier z_k - lam_k stays >= 0 until free_slack()); J = L^-T.
 * Returns 0 if Hc or a slack penalty Z_k is not positive. */
static int start(nmpc_qp *qp)
{
    int a, c, k;
    qp->active_set.n_x = NMPC_QP_NW;
    qp->active_set.n_active = 0;
    for (k = 0; k < qp->condensing.n_sides + qp->condensing.n_soft; ++k)
        qp->active_set.is_active[k] = 0;
    for (k = 0; k < qp->condensing.n_soft; ++k) {
        qp->active_set.slack_var[k] = -1;
        if (!(qp->condensing.side_Z[k] > 0))
            return 0;
    }
    if (!qp->active_set.hessian_ok)
        return 0;
    /* (only the first n_x entries of a column are ever read; free_slack() zeroes a new one's) */
    for (c = 0; c < NMPC_QP_NW; ++c)
        for (a = 0; a < NMPC_QP_NW; ++a)
            qp->active_set.Jc[c][a] = qp->active_set.Linv[c][a];
    /* V = -Hc^-1 gc = -L^-T (L^-1 gc) */
    for (c = 0; c < NMPC_QP_NW; ++c) {
        nmpc_real s = 0;
        for (a = 0; a < NMPC_QP_NW; ++a)
            s += qp->active_set.Linv[c][a] * qp->condensing.gc[a];
        qp->active_set.Jn[c] = s;
    }
    for (a = 0; a < NMPC_QP_NW; ++a)
        qp->active_set.unknowns[a] = 0;
    for (c = 0; c < NMPC_QP_NW; ++c)
        for (a = 0; a < NMPC_QP_NW; ++a)
            qp->active_set.unknowns[a] -= qp->active_set.Linv[c][a] * qp->active_set.Jn[c];
    return 1;
}

/* For constraint id: d = J'n (n its normal: sign G_r on V, 1 on the slack if it is free); returns
 * |d2|^2 (d2: the entries from n_active on), and |d|^2 in *dd */
static nmpc_real project(nmpc_qp *qp, int id, nmpc_real *dd)
{
    int a, c, nn = 0;
    const int n = qp->active_set.n_x, q = qp->active_set.n_active, k = id >= qp->condensing.n_sides ? id - qp->condensing.n_sides : id;
    const int slack = k < qp->condensing.n_soft ? qp->active_set.slack_var[k] : -1;
    nmpc_real d2 = 0, all = 0, nv[NMPC_QP_NW];
    for (a = 0; a < NMPC_QP_NW; ++a)
        nv[a] = 0;
    if (id < qp->condensing.n_sides) {
        const int r = qp->condensing.side_row[id];
        const nmpc_real *g = qp->condensing.G[r / NMPC_NG][r % NMPC_NG], sg = qp->condensing.side_sign[id];
        nn = NMPC_QP_NCOL(r / NMPC_NG);
        for (a = 0; a < nn; ++a)
            nv[a] = sg * g[a];
    }
    for (c = 0; c < n; ++c) {
        const nmpc_real *j = qp->active_set.Jc[c];
        nmpc_real s = slack >= 0 ? j[slack] : (nmpc_real)0;
        for (a = 0; a < nn; ++a)
            s += nv[a] * j[a];
        qp->active_set.Jn[c] = s;
        all += s * s;
        if (c >= q)
            d2 += s * s;
    }
    *dd = all;
    return d2;
}

/* v <- R^-1 v for the first n_active entries: back substitution along R's columns (axpy), which has
 * no chain of dependent sums */
static void solve_r(nmpc_qp *qp, nmpc_real *v)
{
    int a, c;
    for (c = qp->active_set.n_active - 1; c >= 0; --c) {
        const nmpc_real *rc = qp->active_set.Rc[c], x = v[c] / rc[c];
        v[c] = x;
        for (a = 0; a < c; ++a)
            v[a] -= rc[a] * x;
    }
}

/* For constraint id: d = J'n as in project(), the primal step z = J2 d2 (J2: the columns from n_active
 * on) and the dual step r = R^-1 d1; returns |d2|^2 = n'z, and |d|^2 in *dd */
static nmpc_real direction(nmpc_qp *qp, int id, nmpc_real *dd)
{
    int a, c;
    const int n = qp->active_set.n_x, q = qp->active_set.n_active;
    const nmpc_real d2 = project(qp, id, dd);
    for (a = 0; a < n; ++a)
        qp->active_set.zstep[a] = 0;
    for (c = q; c < n; ++c) {
        const nmpc_real *j = qp->active_set.Jc[c], dc = qp->active_set.Jn[c];
        for (a = 0; a < n; ++a)
            qp->active_set.zstep[a] += dc * j[a];
    }
    for (c = 0; c < q; ++c)
        qp->active_set.rstep[c] = qp->active_set.Jn[c];
    solve_r(qp, qp->active_set.rstep);
    return d2;
}

/* Adds constraint id (its d from project() or direction()) with multiplier up: rotations reduce d2 to its first
 * entry, the same rotations act on J's columns, and d1 with that entry becomes R's new column. */
static void add_constraint(nmpc_qp *qp, int id, nmpc_real up)
{
    int j;
    const int q = qp->active_set.n_active;
    nmpc_real c, s;
    for (j = qp->active_set.n_x - 1; j > q; --j) {
        qp->active_set.Jn[j - 1] = givens(qp->active_set.Jn[j - 1], qp->active_set.Jn[j], &c, &s);
        qp->active_set.Jn[j] = 0;
        if (s != 0 || c != 1) /* (c = -1, s = 0 turns the sign: not the identity) */
            rotate_pair(qp, j - 1, j, c, s);
    }
    for (j = 0; j <= q; ++j)
        qp->active_set.Rc[q][j] = qp->active_set.Jn[j];
    qp->active_set.active[q] = id;
    qp->active_set.multipliers[q] = up;
    qp->active_set.is_active[id] = 1;
    qp->active_set.n_active = q + 1;
}

/* Drops the active constraint at position l: its column leaves R (Rc[c] = column c), rotations of
 * rows l.. restore the triangle, and the same rotations act on J's columns l.. */
static void drop_constraint(nmpc_qp *qp, int l)
{
    int j, c;
    const int q = qp->active_set.n_active;
    nmpc_real cs, sn;
    qp->active_set.is_active[qp->active_set.active[l]] = 0;
    for (j = l; j + 1 < q; ++j) {
        qp->active_set.active[j] = qp->active_set.active[j + 1];
        qp->active_set.multipliers[j] = qp->active_set.multipliers[j + 1];
        for (c = 0; c <= j + 1; ++c)
            qp->active_set.Rc[j][c] = qp->active_set.Rc[j + 1][c];
    }
    for (j = l; j + 1 < q; ++j) {
        qp->active_set.Rc[j][j] = givens(qp->active_set.Rc[j][j], qp->active_set.Rc[j][j + 1], &cs, &sn);
        qp->active_set.Rc[j][j + 1] = 0;
        if (sn == 0 && cs == 1)
            continue;
        for (c = j + 1; c + 1 < q; ++c) {
            const nmpc_real a = qp->active_set.Rc[c][j], b = qp->active_set.Rc[c][j + 1];
            qp->active_set.Rc[c][j] = cs * a + sn * b;
            qp->active_set.Rc[c][j + 1] = -sn * a + cs * b;
        }
        rotate_pair(qp, j, j + 1, cs, sn);
    }
    qp->active_set.n_active = q - 1;
}

/* Frees the slack of soft side k (its bound's multiplier z_k - lam_k has reached 0): s_k becomes the
 * unknown x[n_x] with Hessian Z_k, i.e. J gains the column e/sqrt(Z_k). If side k is active (at l), its
 * normal gains that entry: R's column l a new entry in row n_x, which is moved to row q (J2's columns
 * are any basis) and rotated into the triangle with rows l..q-1, those rotations acting on J's columns. */
static void free_slack(nmpc_qp *qp, int k)
{
    int c, j, l = -1;
    const int v = qp->active_set.n_x, q = qp->active_set.n_active;
    nmpc_real w[NMPC_QP_NX], cs, sn;
    for (c = 0; c < v; ++c)
        qp->active_set.Jc[c][v] = 0;
    for (c = 0; c <= v; ++c)
        qp->active_set.Jc[v][c] = 0;
    qp->active_set.Jc[v][v] = 1 / NMPC_SQRT(qp->condensing.side_Z[k]);
    qp->active_set.unknowns[v] = 0;
    qp->active_set.slack_var[k] = v;
    qp->active_set.n_x = v + 1;
    for (c = 0; c < q; ++c)
        if (qp->active_set.active[c] == k)
            l = c;
    if (l < 0)
        return;
    /* J's column v to position q (swap with the J2 column there; both are orthogonal to the normals) */
    for (c = 0; c <= v; ++c) {
        const nmpc_real t = qp->active_set.Jc[q][c];
        qp->active_set.Jc[q][c] = qp->active_set.Jc[v][c];
        qp->active_set.Jc[v][c] = t;
    }
    /* the row q of [R; w']: w has the entry 1/sqrt(Z_k) in column l; rotations with rows l..q-1 */
    for (c = 0; c < q; ++c)
        w[c] = c == l ? qp->active_set.Jc[q][v] : (nmpc_real)0;
    for (j = l; j < q; ++j) {
        qp->active_set.Rc[j][j] = givens(qp->active_set.Rc[j][j], w[j], &cs, &sn);
        w[j] = 0;
        for (c = j + 1; c < q; ++c) {
            const nmpc_real a = qp->active_set.Rc[c][j], b = w[c];
            qp->active_set.Rc[c][j] = cs * a + sn * b;
            w[c] = -sn * a + cs * b;
        }
        rotate_pair(qp, j, q, cs, sn);
    }
}

/* The result in the fields finish() reads (V, lam, s) and the KKT residuals at it:
 *   res_dual: stationarity in V (Hc V + gc - G'(sign lam)) and in each soft slack: Z s + z - lam - mu_s
 *   for a free slack (mu_s its bound's multiplier), the sign of mu_s = z - lam for a fixed one;
 *   res_primal: the largest violation of a side or a slack bound;
 *   mu: the mean |multiplier x value| of the sides (complementarity; 0 up to rounding). */
static void results(nmpc_qp *qp)
{
    int a, k, l;
    const int ns = qp->condensing.n_sides, nsoft = qp->condensing.n_soft;
    nmpc_real rd = 0, rp = 0, comp = 0;
    for (k = 0; k < ns; ++k)
        qp->condensing.side_lam[k] = qp->condensing.side_s[k] = 0;
    for (a = 0; a < NMPC_QP_NW; ++a)
        qp->condensing.V[a] = qp->active_set.unknowns[a];
    rows_times(qp, qp->condensing.V, 1);
    for (l = 0; l < qp->active_set.n_active; ++l)
        if (qp->active_set.active[l] < ns)
            qp->condensing.side_lam[qp->active_set.active[l]] = qp->active_set.multipliers[l];
    for (k = 0; k < nsoft; ++k) {
        const nmpc_real lam = qp->condensing.side_lam[k];
        if (qp->active_set.slack_var[k] < 0) {
            rd = max_abs(rd, lam > qp->condensing.side_z[k] ? lam - qp->condensing.side_z[k] : (nmpc_real)0);
        } else {
            const nmpc_real s = qp->active_set.unknowns[qp->active_set.slack_var[k]];
            nmpc_real mus = 0;
            for (l = 0; l < qp->active_set.n_active; ++l)
                if (qp->active_set.active[l] == ns + k)
                    mus = qp->active_set.multipliers[l];
            qp->condensing.side_s[k] = s > 0 ? s : (nmpc_real)0;
            rp = max_abs(rp, s < 0 ? s : (nmpc_real)0);
            rd = max_abs(rd, qp->condensing.side_Z[k] * s + qp->condensing.side_z[k] - lam - mus);
        }
    }
    for (k = 0; k < ns; ++k) {
        const nmpc_real v = constraint_value(qp, k);
        rp = max_abs(rp, v < 0 ? v : (nmpc_real)0);
        comp += qp->condensing.side_lam[k] * NMPC_FABS(v);
    }
    dense_stationarity(qp, qp->active_set.Jn);
    for (a = 0; a < NMPC_QP_NW; ++a)
        rd = max_abs(rd, qp->active_set.Jn[a]);
    qp->res_dual = rd;
    qp->res_primal = rp;
    qp->res_dynamics = 0; /* the states are eliminated: the dynamics hold exactly (see finish) */
    qp->mu = ns > 0 ? comp / ns : 0;
}

/* Hot start (warm_start = 1): the constraints active at the end of the last solve in this struct (its
 * active[], n_active and freed slacks) are taken as the start's active set W, without steps: from the
 * unconstrained minimum x0 (with those slacks free), each one's normal is added to J and R (skipped if
 * it depends on those before), then the equality-constrained minimum on W follows in closed form,
 * x = x0 + J1 w with R'w = -c_W(x0), and its multipliers u = R^-1 w. If they are dual feasible (u >= 0,
 * and u <= z on a soft side whose slack is fixed) the dual method goes on from there; else it starts
 * cold. Entries of the last solve that do not fit the current QP are skipped, so any struct contents
 * give a correct start. Returns the number of constraints added (they count as iterations). */
static int hot_start(nmpc_qp *qp, const int *prev, int n_prev, const unsigned char *freed)
{
    int k, l, a, c, added = 0, ok = 1;
    const int nc = qp->condensing.n_sides + qp->condensing.n_soft;
    nmpc_real w[NMPC_QP_NX], dd, d2;
    for (k = 0; k < qp->condensing.n_soft; ++k)
        if (freed[k]) {
            free_slack(qp, k);
            qp->active_set.unknowns[qp->active_set.slack_var[k]] = -qp->condensing.side_z[k] / qp->condensing.side_Z[k]; /* the slack's unconstrained minimum */
        }
    for (l = 0; l < n_prev; ++l) {
        const int id = prev[l];
        if (id < 0 || id >= nc || qp->active_set.is_active[id] || qp->active_set.n_active >= qp->active_set.n_x)
            continue;
        if (id >= qp->condensing.n_sides && qp->active_set.slack_var[id - qp->condensing.n_sides] < 0)
            continue; /* the bound of a fixed slack */
        d2 = project(qp, id, &dd);
        if (!(d2 > NMPC_QP_DEPENDENT * dd))
            continue;
        add_constraint(qp, id, 0);
        ++added;
    }
    if (added == 0)
        return 0;
    rows_times(qp, qp->active_set.unknowns, 1);
    for (l = 0; l < qp->active_set.n_active; ++l) {
        const nmpc_real *rl = qp->active_set.Rc[l];
        nmpc_real sum = -constraint_value(qp, qp->active_set.active[l]);
        for (c = 0; c < l; ++c)
            sum -= rl[c] * w[c];
        w[l] = sum / rl[l];
    }
    for (l = 0; l < qp->active_set.n_active; ++l)
        for (a = 0; a < qp->active_set.n_x; ++a)
            qp->active_set.unknowns[a] += w[l] * qp->active_set.Jc[l][a];
    solve_r(qp, w);
    for (l = 0; l < qp->active_set.n_active; ++l) {
        const int id = qp->active_set.active[l];
        qp->active_set.multipliers[l] = w[l];
        ok = ok && qp->active_set.multipliers[l] >= 0 && !(id < qp->condensing.n_soft && qp->active_set.slack_var[id] < 0 && qp->active_set.multipliers[l] > qp->condensing.side_z[id]);
    }
    if (ok)
        return added;
    start(qp); /* not dual feasible: cold */
    return added;
}

/* the most violated constraint that is not active (by more than the tolerance), or -1 */
static int most_violated(nmpc_qp *qp, nmpc_real *value)
{
    int k, p = -1;
    nmpc_real worst = -qp->tolerance;
    rows_times(qp, qp->active_set.unknowns, 1);
    for (k = 0; k < qp->condensing.n_sides + qp->condensing.n_soft; ++k) {
        const nmpc_real v = qp->active_set.is_active[k] ? (nmpc_real)0 : constraint_value(qp, k);
        if (v < worst) {
            worst = v;
            p = k;
        }
    }
    *value = worst;
    return p;
}

static int end_solve(nmpc_qp *qp, int status, int iterations)
{
    qp->iterations = iterations;
    results(qp);
    finish(qp, status != NMPC_QP_SUCCESS);
    if (status == NMPC_QP_SUCCESS && !(qp->res_dual - qp->res_dual == 0))
        status = NMPC_QP_NAN;
    return status;
}

void nmpc_qp_prepare(nmpc_qp *qp)
{
    condense_matrices(qp);
    factor_hessian(qp);
}

int nmpc_qp_solve_prepared(nmpc_qp *qp)
{
    int it = 0, a, l, n_prev = 0, prev[NMPC_QP_NX];
    unsigned char freed[NMPC_QP_NS];
    if (qp->warm_start) { /* the last solve's active set, before start() clears it */
        n_prev = qp->active_set.n_active >= 0 && qp->active_set.n_active <= NMPC_QP_NX ? qp->active_set.n_active : 0;
        for (l = 0; l < n_prev; ++l)
            prev[l] = qp->active_set.active[l];
        for (l = 0; l < NMPC_QP_NS; ++l)
            freed[l] = l < qp->condensing.n_soft && qp->condensing.n_soft <= NMPC_QP_NS && qp->active_set.slack_var[l] >= 0;
    }
    condense_vectors(qp);
    sides(qp);
    if (!start(qp)) {
        for (a = 0; a < NMPC_QP_NX; ++a)
            qp->active_set.unknowns[a] = 0;
        for (a = 0; a < qp->condensing.n_soft; ++a)
            qp->active_set.slack_var[a] = -1;
        return end_solve(qp, NMPC_QP_FACTORIZATION, 0);
    }
    if (qp->warm_start)
        it = hot_start(qp, prev, n_prev, freed);
    for (;;) {
        nmpc_real cp, up = 0;
        const int p = most_violated(qp, &cp);
        if (p < 0)
            return end_solve(qp, NMPC_QP_SUCCESS, it);
        if (!(cp == cp))
            return end_solve(qp, NMPC_QP_NAN, it);
        /* raise p's multiplier until p holds; on the way, the step stops where an active multiplier
         * reaches 0 (drop it: t1) or a fixed slack's bound multiplier z_k - lam_k does (free it: t3) */
        for (;;) {
            nmpc_real dd, d2, t1 = 0, t2 = 0, t3 = 0, t;
            int drop = -1, slack = -1, full;
            if (it >= qp->max_iterations)
                return end_solve(qp, NMPC_QP_MAXITER, it);
            ++it;
            d2 = direction(qp, p, &dd);
            for (l = 0; l < qp->active_set.n_active; ++l) {
                const int k = qp->active_set.active[l];
                const nmpc_real r = qp->active_set.rstep[l];
                if (r > 0) {
                    const nmpc_real ratio = qp->active_set.multipliers[l] / r;
                    if (drop < 0 || ratio < t1) {
                        t1 = ratio;
                        drop = l;
                    }
                } else if (r < 0 && k < qp->condensing.n_soft && qp->active_set.slack_var[k] < 0) {
                    const nmpc_real room = qp->condensing.side_z[k] - qp->active_set.multipliers[l], ratio = room > 0 ? room / -r : (nmpc_real)0;
                    if (slack < 0 || ratio < t3) {
                        t3 = ratio;
                        slack = k;
                    }
                }
            }
            if (p < qp->condensing.n_soft && qp->active_set.slack_var[p] < 0) { /* p's own multiplier rises at rate 1 */
                const nmpc_real room = qp->condensing.side_z[p] - up, ratio = room > 0 ? room : (nmpc_real)0;
                if (slack < 0 || ratio < t3) {
                    t3 = ratio;
                    slack = p;
                }
            }
            full = d2 > NMPC_QP_DEPENDENT * dd;
            if (full)
                t2 = -cp / d2;
            if (!full && drop < 0 && slack < 0)
                return end_solve(qp, NMPC_QP_INFEASIBLE, it);
            /* the shortest of the three (a full step wins ties: it ends the inner loop) */
            t = full ? t2 : drop >= 0 ? t1 : t3;
            if (drop >= 0 && t1 < t)
                t = t1;
            if (slack >= 0 && t3 < t)
                t = t3;
            if (!(t - t == 0))
                return end_solve(qp, NMPC_QP_NAN, it);
            for (l = 0; l < qp->active_set.n_active; ++l)
                qp->active_set.multipliers[l] -= t * qp->active_set.rstep[l];
            up += t;
            if (full) {
                for (a = 0; a < qp->active_set.n_x; ++a)
                    qp->active_set.unknowns[a] += t * qp->active_set.zstep[a];
                cp += t * d2;
            }
            if (full && t == t2) {
                add_constraint(qp, p, up);
                break;
            }
            if (drop >= 0 && t == t1) {
                qp->active_set.multipliers[drop] = 0;
                drop_constraint(qp, drop);
            } else {
                free_slack(qp, slack);
            }
        }
    }
}
