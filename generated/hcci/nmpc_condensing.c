/* nmpc_condensing.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * Full condensing of the OCP QP, the inequality sides and the OCP solution from the dense unknowns: the
 * part the two dense methods (nmpc_qp_condensed.c: interior point; nmpc_qp_active_set.c: dual active set)
 * share. Part of nmpc_qp.c.
 */

#define NMPC_QP_NCOL(i) (((i) + 1) * NMPC_NU)  /* the rows of stage i depend on du_0..du_i only */

/* ---- 1. condensing ----
 * Gam_0 = 0;  Gam_{i+1} = A_i Gam_i + [0 .. B_i .. 0]: the states' dependence on U. The matrices
 * (condense_matrices, from A, B, C, D and the Hessian: Q, S, R or the factor, nmpc_qp.h) and the vectors
 * (condense_vectors, from dz0, b, q, r) are separate, so that real-time iterations condense the
 * matrices before the measurement and only the vectors after it (nmpc_qp_prepare /
 * nmpc_qp_solve_prepared).
 * Stage cost in U (E_i U = du_i):  Hc += Gam'Q Gam + E'S Gam + Gam'S'E + E'R E;  the terminal stage alike.
 * Rows: G_i = C_i Gam_i + D_i E_i. Gam_i has n_i = i NU nonzero columns, the others are kept 0: every
 * inner loop runs along a whole row of NMPC_QP_NW entries, a fixed trip count the compiler
 * vectorises, although it multiplies zeros. Hc is exact in its lower triangle and mirrored at the end. */
/* The unknowns from U to V = M U (v_i = du_0 + .. + du_i): U = M^-1 V with du_k = v_k - v_{k-1}, so
 *   Hc <- M^-T Hc M^-1,  G <- G M^-1:  column block k becomes (block k) - (block k+1), and for Hc the
 * row blocks likewise (ascending k reads block k+1 before it changes). Exact in the zeros: an input
 * row's U entries (e_a in blocks 0..i) differ to exactly e_a in block i. */
static void to_cumulative(nmpc_qp *qp)
{
    int i, j, a, c;
    for (a = 0; a < NMPC_QP_NW; ++a)
        for (c = 0; c + NMPC_NU < NMPC_QP_NW; ++c)
            qp->condensing.Hc[a][c] -= qp->condensing.Hc[a][c + NMPC_NU];
    for (a = 0; a + NMPC_NU < NMPC_QP_NW; ++a)
        for (c = 0; c < NMPC_QP_NW; ++c)
            qp->condensing.Hc[a][c] -= qp->condensing.Hc[a + NMPC_NU][c];
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j)
            for (c = 0; c + NMPC_NU < NMPC_QP_NW; ++c)
                qp->condensing.G[i][j][c] -= qp->condensing.G[i][j][c + NMPC_NU];
}

/* Whether more rows have exactly one nonzero entry in the cumulative V than in U: one pass over G
 * counts both (an entry of row r in V is G_r[c] - G_r[c + NU], the last block's G_r[c]) */
static int cumulative_is_simpler(const nmpc_qp *qp)
{
    int i, j, c, in_u = 0, in_v = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real *g = qp->condensing.G[i][j];
            int nnz_u = 0, nnz_v = 0;
            for (c = 0; c < NMPC_QP_NW; ++c) {
                const nmpc_real next = c + NMPC_NU < NMPC_QP_NW ? g[c + NMPC_NU] : (nmpc_real)0;
                nnz_u += g[c] != 0;
                nnz_v += g[c] - next != 0;
            }
            in_u += nnz_u == 1;
            in_v += nnz_v == 1;
        }
    return in_v > in_u;
}

/* Rows with exactly one nonzero entry in V are simple bounds (coefficient and column kept); all others
 * are dense. Decided from the data, once per prepare: correct for any QP, fast for the input rows. */
static void row_kinds(nmpc_qp *qp)
{
    int i, j, c;
    qp->condensing.n_dense = qp->condensing.n_simple = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            int nnz = 0, col = 0;
            for (c = 0; c < NMPC_QP_NW; ++c)
                if (qp->condensing.G[i][j][c] != 0) {
                    ++nnz;
                    col = c;
                }
            if (nnz == 1) {
                qp->condensing.simple_row[qp->condensing.n_simple] = i * NMPC_NG + j;
                qp->condensing.simple_col[qp->condensing.n_simple] = col;
                qp->condensing.simple_coef[qp->condensing.n_simple] = qp->condensing.G[i][j][col];
                ++qp->condensing.n_simple;
            } else {
                qp->condensing.dense_row[qp->condensing.n_dense++] = i * NMPC_NG + j;
            }
        }
}

/* out = M Gam over the nonzero entries of M only (M: A, C, and Q or the Hessian factor Lz). The
 * Jacobians of the du augmentation have many exact zeros (the previous-input rows of A, the input rows
 * of C, a terminal Q without state weights), so the product skips each zero entry of a row: a branch
 * that takes the same way for every call at the same row, while the whole rows of NMPC_QP_NW entries of
 * Gam are vectorised. (m is not const: C99 does not convert a pointer to arrays to one to const
 * arrays.) */
static void sparse_times_gam(nmpc_real m[][NMPC_NZ], int rows, nmpc_real gam[NMPC_NZ][NMPC_QP_NW], nmpc_real out[][NMPC_QP_NW])
{
    int a, e, c;
    nmpc_real acc[NMPC_QP_NW]; /* a local sum: out may be a neighbour of gam in the struct, which
                                        * keeps the compiler from vectorising a sum into out itself */
    for (a = 0; a < rows; ++a) {
        for (c = 0; c < NMPC_QP_NW; ++c)
            acc[c] = 0;
        for (e = 0; e < NMPC_NZ; ++e) {
            const nmpc_real v = m[a][e];
            if (v == 0)
                continue;
            for (c = 0; c < NMPC_QP_NW; ++c)
                acc[c] += v * gam[e][c];
        }
        for (c = 0; c < NMPC_QP_NW; ++c)
            out[a][c] = acc[c];
    }
}

/* Hc += [Gam_i; E_i]' [Q S'; S R] [Gam_i; E_i] from Q, S, R (stage N: Gam_N' Q_N Gam_N) */
static void stage_cost(nmpc_qp *qp, int i)
{
    const int n = i * NMPC_NU;
    nmpc_real W[NMPC_NZ][NMPC_QP_NW];
    int a, c, e;
    /* (Gam_0 = 0: stage 0 adds R only) */
    if (i > 0) {
        /* Hc += Gam'W with W = Q Gam: one row of Gam at a time */
        sparse_times_gam(qp->Q[i], NMPC_NZ, qp->condensing.Gam[i], W);
        for (e = 0; e < NMPC_NZ; ++e)
            for (a = 0; a < n; ++a) {
                const nmpc_real g = qp->condensing.Gam[i][e][a];
                for (c = 0; c < NMPC_QP_NW; ++c)
                    qp->condensing.Hc[a][c] += g * W[e][c];
            }
    }
    if (i >= NMPC_N) /* (>=: tells the compiler's bounds analysis that i < N below) */
        return;
    /* the rows of du_i (U index n + a): S Gam left of the diagonal block, and R */
    for (a = 0; a < NMPC_NU; ++a) {
        for (e = 0; e < NMPC_NZ && i > 0; ++e) {
            const nmpc_real se = qp->S[i][a][e];
            for (c = 0; c < NMPC_QP_NW; ++c)
                qp->condensing.Hc[n + a][c] += se * qp->condensing.Gam[i][e][c]; /* (0 from column n on) */
        }
        for (c = 0; c <= a; ++c)
            qp->condensing.Hc[n + a][n + c] += qp->R[i][a][c];
    }
}

/* The same from the factor (hessian_factor): K = Lz Gam_i + Lu E_i has NL rows where Q Gam has NZ,
 *   Hc += K'K + Gam' diag(Qd) Gam + (the rows of du_i) Sd Gam + Rd.
 * A Gauss-Newton Hessian has NL = NY output rows, usually far fewer than NZ. A row of the factor that
 * is zero (stage N without a terminal cost) and zero entries of Qd and Sd are skipped. */
static void stage_cost_factored(nmpc_qp *qp, int i)
{
    const int n = i * NMPC_NU, ncol = i < NMPC_N ? n + NMPC_NU : n; /* nonzero columns of K */
    nmpc_real K[NMPC_QP_NL][NMPC_QP_NW];
    int l, a, c, e;
    if (i > 0) {
        sparse_times_gam(qp->Lz[i], NMPC_QP_NL, qp->condensing.Gam[i], K);
    } else {
        for (l = 0; l < NMPC_QP_NL; ++l)
            for (c = 0; c < NMPC_QP_NW; ++c)
                K[l][c] = 0;
    }
    for (l = 0; l < NMPC_QP_NL && i < NMPC_N; ++l)
        for (c = 0; c < NMPC_NU; ++c)
            K[l][n + c] = qp->Lu[i][l][c]; /* (Gam_i is 0 from column n on) */
    for (l = 0; l < NMPC_QP_NL; ++l) {
        int live = 0;
        for (c = 0; c < NMPC_QP_NW; ++c)
            live |= K[l][c] != 0;
        if (!live)
            continue;
        for (a = 0; a < ncol; ++a) {
            const nmpc_real k = K[l][a];
            for (c = 0; c <= a; ++c) /* (the lower triangle: mirrored at the end) */
                qp->condensing.Hc[a][c] += k * K[l][c];
        }
    }
    for (e = 0; e < NMPC_NZ && i > 0; ++e) {
        const nmpc_real d = qp->Qd[i][e];
        if (d == 0)
            continue;
        for (a = 0; a < n; ++a) {
            const nmpc_real g = d * qp->condensing.Gam[i][e][a];
            for (c = 0; c <= a; ++c)
                qp->condensing.Hc[a][c] += g * qp->condensing.Gam[i][e][c];
        }
    }
    if (i >= NMPC_N) /* (>=: tells the compiler's bounds analysis that i < N below) */
        return;
    for (a = 0; a < NMPC_NU; ++a) {
        for (e = 0; e < NMPC_NZ && i > 0; ++e) {
            const nmpc_real se = qp->Sd[i][a][e];
            if (se == 0)
                continue;
            for (c = 0; c < NMPC_QP_NW; ++c)
                qp->condensing.Hc[n + a][c] += se * qp->condensing.Gam[i][e][c]; /* (0 from column n on) */
        }
        for (c = 0; c <= a; ++c)
            qp->condensing.Hc[n + a][n + c] += qp->Rd[i][a][c];
    }
}

static void condense_matrices(nmpc_qp *qp)
{
    int i, a, c, j;
    for (a = 0; a < NMPC_QP_NW; ++a)
        for (c = 0; c < NMPC_QP_NW; ++c)
            qp->condensing.Hc[a][c] = 0;
    for (a = 0; a < NMPC_NZ; ++a)
        for (c = 0; c < NMPC_QP_NW; ++c)
            qp->condensing.Gam[0][a][c] = 0;
    for (i = 0; i <= NMPC_N; ++i) {
        const int n = i * NMPC_NU;
        if (qp->hessian_factor)
            stage_cost_factored(qp, i);
        else
            stage_cost(qp, i);
        if (i == NMPC_N)
            break;
        /* constraint rows of stage i: G_i = C Gam_i, then D in the columns of du_i (Gam_0 = 0) */
        if (i > 0) {
            sparse_times_gam(qp->C[i], NMPC_NG, qp->condensing.Gam[i], qp->condensing.G[i]);
        } else {
            for (j = 0; j < NMPC_NG; ++j)
                for (c = 0; c < NMPC_QP_NW; ++c)
                    qp->condensing.G[i][j][c] = 0;
        }
        for (j = 0; j < NMPC_NG; ++j)
            for (c = 0; c < NMPC_NU; ++c)
                qp->condensing.G[i][j][n + c] = qp->D[i][j][c];
        /* next stage: Gam_{i+1} = A Gam_i + B E_i */
        if (i > 0) {
            sparse_times_gam(qp->A[i], NMPC_NZ, qp->condensing.Gam[i], qp->condensing.Gam[i + 1]);
        } else {
            for (a = 0; a < NMPC_NZ; ++a)
                for (c = 0; c < NMPC_QP_NW; ++c)
                    qp->condensing.Gam[i + 1][a][c] = 0;
        }
        for (a = 0; a < NMPC_NZ; ++a)
            for (c = 0; c < NMPC_NU; ++c)
                qp->condensing.Gam[i + 1][a][n + c] = qp->B[i][a][c];
    }
    for (a = 0; a < NMPC_QP_NW; ++a)
        for (c = a + 1; c < NMPC_QP_NW; ++c)
            qp->condensing.Hc[a][c] = qp->condensing.Hc[c][a];
    qp->condensing.cumulative = cumulative_is_simpler(qp);
    if (qp->condensing.cumulative)
        to_cumulative(qp);
    row_kinds(qp);
}

/* The vectors: the free response gam_0 = dz0, gam_{i+1} = A_i gam_i + b_i, the rows' constants
 * gcon_i = C_i gam_i, and the condensed gradient gc = sum_i Gam_i'(Q_i gam_i + q_i) + E_i'(S_i gam_i + r_i)
 * by its adjoint recursion (no Gam needed):
 *   lam_N = Q_N gam_N + q_N;  gc_k = S_k gam_k + r_k + B_k' lam_{k+1},  lam_k = Q_k gam_k + q_k + A_k' lam_{k+1}.
 * An SQP iterate of the simulated trajectory has dz0 = 0 and b = 0, so gam = 0 throughout: the products
 * with a zero gam_i are left out (they add exact zeros), which is most of this function's work there. */
static void condense_vectors(nmpc_qp *qp)
{
    int i, a, c, j;
    nmpc_real lam[NMPC_NZ], next[NMPC_NZ], hz[NMPC_NZ], hu[NMPC_NU];
    const nmpc_real du0[NMPC_NU] = {0};
    int gam_zero[NMPC_N + 1], zero = 1; /* gam_i == 0 */
    for (a = 0; a < NMPC_NZ; ++a) {
        qp->condensing.gam[0][a] = qp->dz0[a];
        zero &= qp->dz0[a] == 0;
    }
    gam_zero[0] = zero;
    for (i = 0; i < NMPC_N; ++i) {
        for (j = 0; j < NMPC_NG; ++j) {
            nmpc_real s = 0;
            if (!gam_zero[i])
                for (c = 0; c < NMPC_NZ; ++c)
                    s += qp->C[i][j][c] * qp->condensing.gam[i][c];
            qp->condensing.gcon[i][j] = s;
        }
        zero = 1;
        for (a = 0; a < NMPC_NZ; ++a) {
            nmpc_real s = qp->b[i][a];
            if (!gam_zero[i])
                for (c = 0; c < NMPC_NZ; ++c)
                    s += qp->A[i][a][c] * qp->condensing.gam[i][c];
            qp->condensing.gam[i + 1][a] = s;
            zero &= s == 0;
        }
        gam_zero[i + 1] = zero;
    }
    if (!gam_zero[NMPC_N])
        nmpc_qp_hessian_times(qp, NMPC_N, qp->condensing.gam[NMPC_N], du0, hz, hu);
    for (a = 0; a < NMPC_NZ; ++a)
        lam[a] = gam_zero[NMPC_N] ? qp->q[NMPC_N][a] : qp->q[NMPC_N][a] + hz[a];
    for (i = NMPC_N - 1; i >= 0; --i) {
        /* (Q_i gam_i, S_i gam_i) = hz, hu of the stage Hessian times (gam_i, 0) */
        if (!gam_zero[i])
            nmpc_qp_hessian_times(qp, i, qp->condensing.gam[i], du0, hz, hu);
        for (a = 0; a < NMPC_NU; ++a) {
            nmpc_real s = gam_zero[i] ? qp->r[i][a] : qp->r[i][a] + hu[a];
            for (c = 0; c < NMPC_NZ; ++c)
                s += qp->B[i][c][a] * lam[c];
            qp->condensing.gc[i * NMPC_NU + a] = s;
        }
        if (i == 0)
            break;
        for (a = 0; a < NMPC_NZ; ++a) {
            nmpc_real s = gam_zero[i] ? qp->q[i][a] : qp->q[i][a] + hz[a];
            for (c = 0; c < NMPC_NZ; ++c)
                s += qp->A[i][c][a] * lam[c];
            next[a] = s;
        }
        for (a = 0; a < NMPC_NZ; ++a)
            lam[a] = next[a];
    }
    for (a = 0; a + NMPC_NU < NMPC_QP_NW && qp->condensing.cumulative; ++a)
        qp->condensing.gc[a] -= qp->condensing.gc[a + NMPC_NU]; /* to the cumulative V: gc <- M^-T gc */
}

/* ---- 2. the inequality sides ----
 * Every existing side of every row is one inequality in a flat list, soft sides first:
 *   side k of row r = (i, j):  c_k = sign_k (G_r V + gcon_r) - b_k  >= -s_k,   s_k >= 0 (soft only),
 * sign +1 and b = lg for a lower side, sign -1 and b = -ug for an upper one. Its slack t_k = c_k + s_k
 * >= 0 and multiplier lam_k >= 0, and for a soft side the slack s_k with multiplier lams_k >= 0. The
 * list is built once per QP from has_lg/has_ug/soft, so the interior-point loops below are the same
 * formulas for every side, without branches on the row structure. Hard sides keep s = lams = 0. */
static void sides(nmpc_qp *qp)
{
    int i, j, side, k = 0, pass;
    /* pass 0 lists the soft sides, pass 1 the hard ones */
    for (pass = 0; pass < 2; ++pass) {
        for (i = 0; i < NMPC_N; ++i)
            for (j = 0; j < NMPC_NG; ++j)
                for (side = 0; side < 2; ++side) {
                    const int exists = side == 0 ? qp->has_lg[i][j] : qp->has_ug[i][j];
                    const int soft = qp->soft[i][j] != 0;
                    if (!exists || soft != (pass == 0))
                        continue;
                    qp->condensing.side_row[k] = i * NMPC_NG + j;
                    qp->condensing.side_sign[k] = side == 0 ? (nmpc_real)1 : (nmpc_real)-1;
                    qp->condensing.side_b[k] = side == 0 ? qp->lg[i][j] : -qp->ug[i][j];
                    qp->condensing.side_Z[k] = soft ? (side == 0 ? qp->Zl[i][j] : qp->Zu[i][j]) : (nmpc_real)0;
                    qp->condensing.side_z[k] = soft ? (side == 0 ? qp->zl[i][j] : qp->zu[i][j]) : (nmpc_real)0;
                    ++k;
                }
        if (pass == 0)
            qp->condensing.n_soft = k;
    }
    qp->condensing.n_sides = k;
}

/* gx = G x + (gcon if with_constant) for every row: the dense rows along their whole length (G is zero
 * right of each stage's columns, so the inner loop has one fixed trip count the compiler vectorises),
 * the simple rows by their one entry */
static void rows_times(nmpc_qp *qp, const nmpc_real x[NMPC_QP_NW], int with_constant)
{
    int k, c;
    for (k = 0; k < qp->condensing.n_dense; ++k) {
        const int r = qp->condensing.dense_row[k];
        const nmpc_real *g = qp->condensing.G[r / NMPC_NG][r % NMPC_NG];
        nmpc_real s = with_constant ? qp->condensing.gcon[r / NMPC_NG][r % NMPC_NG] : (nmpc_real)0;
        for (c = 0; c < NMPC_QP_NW; ++c)
            s += g[c] * x[c];
        qp->condensing.gx[r] = s;
    }
    for (k = 0; k < qp->condensing.n_simple; ++k) {
        const int r = qp->condensing.simple_row[k];
        qp->condensing.gx[r] = (with_constant ? qp->condensing.gcon[r / NMPC_NG][r % NMPC_NG] : (nmpc_real)0) + qp->condensing.simple_coef[k] * x[qp->condensing.simple_col[k]];
    }
}

/* out += G' w for a per-row vector w: an axpy along each dense row, one entry per simple row */
static void rows_transpose_add(const nmpc_qp *qp, const nmpc_real w[NMPC_N * NMPC_NG], nmpc_real out[NMPC_QP_NW])
{
    int k, c;
    for (k = 0; k < qp->condensing.n_dense; ++k) {
        const int r = qp->condensing.dense_row[k];
        const nmpc_real *g = qp->condensing.G[r / NMPC_NG][r % NMPC_NG], wr = w[r];
        for (c = 0; c < NMPC_QP_NW; ++c)
            out[c] += g[c] * wr;
    }
    for (k = 0; k < qp->condensing.n_simple; ++k)
        out[qp->condensing.simple_col[k]] += qp->condensing.simple_coef[k] * w[qp->condensing.simple_row[k]];
}

/* out = Hc V + gc - sum_k sign_k lam_k G_r(k)': the dense QP's stationarity residual in V (roww holds the
 * rows' weights afterwards) */
static void dense_stationarity(nmpc_qp *qp, nmpc_real out[NMPC_QP_NW])
{
    int a, c, k;
    for (a = 0; a < NMPC_N * NMPC_NG; ++a)
        qp->condensing.roww[a] = 0;
    for (k = 0; k < qp->condensing.n_sides; ++k)
        qp->condensing.roww[qp->condensing.side_row[k]] -= qp->condensing.side_sign[k] * qp->condensing.side_lam[k];
    for (a = 0; a < NMPC_QP_NW; ++a) {
        nmpc_real s = qp->condensing.gc[a];
        for (c = 0; c < NMPC_QP_NW; ++c)
            s += qp->condensing.Hc[a][c] * qp->condensing.V[c];
        out[a] = s;
    }
    rows_transpose_add(qp, qp->condensing.roww, out);
}

/* max(m, |x|) without a branch: the signs of residuals are random, and a branch per entry mispredicts */
static nmpc_real max_abs(nmpc_real m, nmpc_real x)
{
    x = NMPC_FABS(x);
    return x > m ? x : m;
}

/* Cholesky factorisation L L' of the symmetric matrix in L's lower triangle, in place; pivots are floored
 * at NMPC_QP_PIVOT_FLOOR times their diagonal entry (cholesky_pivot). Returns 0 on a non-finite pivot. */
static int cholesky(nmpc_real L[NMPC_QP_NW][NMPC_QP_NW])
{
    int a, c, e;
    for (c = 0; c < NMPC_QP_NW; ++c) {
        nmpc_real ip;
        const nmpc_real piv = cholesky_pivot(L[c], c);
        if (piv < 0)
            return 0;
        L[c][c] = piv;
        ip = 1 / piv;
        for (a = c + 1; a < NMPC_QP_NW; ++a) {
            nmpc_real s = L[a][c];
            for (e = 0; e < c; ++e)
                s -= L[a][e] * L[c][e];
            L[a][c] = s * ip;
        }
    }
    return 1;
}

/* ---- 4. the OCP solution from V ----
 * du_i = v_i - v_{i-1} from the cumulative V (v_i from U); dz by the dynamics from dz0; the dynamics multipliers by the adjoint recursion
 *   pi_{N-1} = Q_N dz_N + q_N,
 *   pi_{i-1} = Q_i dz_i + q_i + S_i'du_i + A_i'pi_i - C_i'(lam_lg_i - lam_ug_i)   (i = N-1..1),
 * which is the stationarity in dz_i (docs/formulation.md; left out with skip_dynamics_multipliers);
 * stationarity in du_i is then rV. A non-finite
 * primal entry becomes 0 (failed solves), so no NaN leaves. */
static void finish(nmpc_qp *qp, int sanitize)
{
    int i, j, a, c, k;
    /* the sides' multipliers and soft slacks back to the rows (0 where a side does not exist) */
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j)
            qp->lam_lg[i][j] = qp->lam_ug[i][j] = qp->sl[i][j] = qp->su[i][j] = 0;
    for (k = 0; k < qp->condensing.n_sides; ++k) {
        const int r = qp->condensing.side_row[k];
        if (qp->condensing.side_sign[k] > 0) {
            qp->lam_lg[r / NMPC_NG][r % NMPC_NG] = qp->condensing.side_lam[k];
            qp->sl[r / NMPC_NG][r % NMPC_NG] = qp->condensing.side_s[k];
        } else {
            qp->lam_ug[r / NMPC_NG][r % NMPC_NG] = qp->condensing.side_lam[k];
            qp->su[r / NMPC_NG][r % NMPC_NG] = qp->condensing.side_s[k];
        }
    }
    for (i = 0; i < NMPC_N; ++i)
        for (a = 0; a < NMPC_NU; ++a) {
            nmpc_real x = qp->condensing.V[i * NMPC_NU + a] - (i > 0 && qp->condensing.cumulative ? qp->condensing.V[(i - 1) * NMPC_NU + a] : (nmpc_real)0);
            qp->du[i][a] = (sanitize && !(x - x == 0)) ? (nmpc_real)0 : x;
        }
    for (a = 0; a < NMPC_NZ; ++a)
        qp->dz[0][a] = qp->dz0[a];
    for (i = 0; i < NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a) {
            nmpc_real s = qp->b[i][a];
            for (c = 0; c < NMPC_NZ; ++c)
                s += qp->A[i][a][c] * qp->dz[i][c];
            for (c = 0; c < NMPC_NU; ++c)
                s += qp->B[i][a][c] * qp->du[i][c];
            qp->dz[i + 1][a] = (sanitize && !(s - s == 0)) ? (nmpc_real)0 : s;
        }
    for (i = NMPC_N; i >= 1 && !qp->skip_dynamics_multipliers; --i) {
        nmpc_real hz[NMPC_NZ], hu[NMPC_NU];
        nmpc_qp_hessian_times(qp, i, qp->dz[i], qp->du[i < NMPC_N ? i : 0], hz, hu); /* (du unused at N) */
        for (a = 0; a < NMPC_NZ; ++a) {
            nmpc_real s = qp->q[i][a] + hz[a];
            if (i < NMPC_N) {
                for (c = 0; c < NMPC_NZ; ++c)
                    s += qp->A[i][c][a] * qp->pi[i][c];
                for (j = 0; j < NMPC_NG; ++j)
                    s -= qp->C[i][j][a] * (qp->lam_lg[i][j] - qp->lam_ug[i][j]);
            }
            qp->pi[i - 1][a] = s;
        }
    }
}

int nmpc_qp_solve(nmpc_qp *qp)
{
    nmpc_qp_prepare(qp);
    return nmpc_qp_solve_prepared(qp);
}
