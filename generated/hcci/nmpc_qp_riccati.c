/* nmpc_qp_riccati.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The Riccati-based interior point for the OCP QP of nmpc_qp.h (NMPC_QP_METHOD == NMPC_QP_RICCATI). Part
 * of nmpc_qp.c.
 *
 * Every inequality side gets a slack t >= 0 and a multiplier lam >= 0 (t lam -> 0); a soft row's slack s
 * has its own multiplier lam_s (s lam_s -> 0). Per Newton step:
 *   1. eliminate t, lam and s row by row: the row adds d * a a' to the stage Hessian (d = lam/t, reduced
 *      for soft rows) and h * a to the gradient;
 *   2. solve the remaining equality-constrained LQ problem by a backward Riccati recursion and a forward
 *      pass (cost linear in N);
 *   3. recover t, lam, s, lam_s.
 * The Riccati factorisation depends only on the barrier weights, so predictor and corrector share it.
 * The iteration itself (stopping, centring, safeguards) is nmpc_ipm_core.c. Derivation:
 * docs/formulation.md.
 */

/* With hessian_factor (nmpc_qp.h): Q, S, R from the factor and its remainder, which the recursion and
 * the residuals below read */
static void expand_hessian(nmpc_qp *qp)
{
    int i, a, c, l;
    for (i = 0; i <= NMPC_N; ++i) {
        for (a = 0; a < NMPC_NZ; ++a)
            for (c = 0; c < NMPC_NZ; ++c) {
                nmpc_real s = a == c ? qp->Qd[i][a] : (nmpc_real)0;
                for (l = 0; l < NMPC_QP_NL; ++l)
                    s += qp->Lz[i][l][a] * qp->Lz[i][l][c];
                qp->Q[i][a][c] = s;
            }
        if (i == NMPC_N)
            break;
        for (a = 0; a < NMPC_NU; ++a) {
            for (c = 0; c < NMPC_NZ; ++c) {
                nmpc_real s = qp->Sd[i][a][c];
                for (l = 0; l < NMPC_QP_NL; ++l)
                    s += qp->Lu[i][l][a] * qp->Lz[i][l][c];
                qp->S[i][a][c] = s;
            }
            for (c = 0; c < NMPC_NU; ++c) {
                nmpc_real s = qp->Rd[i][a][c];
                for (l = 0; l < NMPC_QP_NL; ++l)
                    s += qp->Lu[i][l][a] * qp->Lu[i][l][c];
                qp->R[i][a][c] = s;
            }
        }
    }
}

/* ---- step 2: the LQ problem ----
 * Square-root Riccati factorisation, for i = N-1..0 with P_N = Q_N (factored once per solve):
 *   M_i = [Rbar Sbar; Sbar' Qbar] + [B A]' P_{i+1} [B A]  (NU+NZ square; bars: plus the rows' barrier terms)
 *   M_i = R'R,  R = [Ruu Ruz; 0 Rzz]   =>   P_i = Rzz'Rzz,  and with P_{i+1} = Rzz'Rzz of stage i+1
 *   [B A]' P_{i+1} [B A] = U'U,  U = Rzz [B A]  (a triangular product and a rank update, no P formed).
 * P_i stays a product, so it is positive semi-definite even when barrier weights reach 1e12 (the
 * explicit form Q + A'PA - St'Rt^{-1}St loses that to cancellation). P_0 is never needed. The factor is
 * upper (M's rows hold its columns) so that every update below runs along contiguous rows, which the
 * compiler vectorises without reassociating a sum. */

/* the heavy rows X (nh of them): R'R + X'X by one Householder reflection per column of [R; X]; column
 * k: v = [R_kk + n; X(:,k)], n = |[R_kk; X(:,k)]|, maps [R_kk; X(:,k)] to [-n; 0]; the reflected row of
 * R is negated to keep the diagonal positive. Columns >= ncols are not needed; X is overwritten. */
static void householder_update_upper(nmpc_real R[NMPC_QP_NM][NMPC_QP_NM], nmpc_real X[][NMPC_QP_NM], int nh, int ncols)
{
    int k, a, h;
    for (k = 0; k < ncols && nh > 0; ++k) {
        nmpc_real sigma = 0, n, v0, tau, w[NMPC_QP_NM];
        const nmpc_real rk = R[k][k];
        for (h = 0; h < nh; ++h)
            sigma += X[h][k] * X[h][k];
        if (sigma == 0)
            continue; /* nothing below the diagonal in this column */
        n = NMPC_SQRT(rk * rk + sigma);
        v0 = rk + n;
        tau = 2 / (v0 * v0 + sigma);
        for (a = k + 1; a < NMPC_QP_NM; ++a)
            w[a] = v0 * R[k][a];
        for (h = 0; h < nh; ++h)
            for (a = k + 1; a < NMPC_QP_NM; ++a)
                w[a] += X[h][k] * X[h][a];
        for (a = k + 1; a < NMPC_QP_NM; ++a) {
            w[a] *= tau;
            R[k][a] = w[a] * v0 - R[k][a]; /* reflected and negated */
        }
        for (h = 0; h < nh; ++h) {
            const nmpc_real xk = X[h][k];
            for (a = k + 1; a < NMPC_QP_NM; ++a)
                X[h][a] -= w[a] * xk;
        }
        R[k][k] = n;
    }
}

/* Cholesky M = R'R in place on rows and columns k0..NM-1 of M's upper triangle, left-looking by rows:
 * row c of R is M's row c less R(k0..c-1, c)' R(k0..c-1, :), summed in a local array in the order k
 * (the same sums as a right-looking update), then scaled by its pivot. The next row's sum does not wait
 * for this row's square root and division, so the two overlap. Only rows < ncols are factored (the rest
 * of the trailing block is not needed then). Each group of rows [lo, hi) sums from column e0 <= lo, a
 * fixed length (the columns left of the diagonal are summed too and never read). The pivots are
 * floored as cholesky_pivot (nmpc_qp_common.c) does, relative to M's diagonal entry before the
 * factorisation. 0 for a non-finite pivot. */
#define NMPC_RIC_Q1 ((NMPC_QP_NM / 4) & ~1)
#define NMPC_RIC_Q2 ((NMPC_QP_NM / 2) & ~1)
#define NMPC_RIC_Q3 ((3 * NMPC_QP_NM / 4) & ~1)
#define NMPC_RIC_CHOL_ROWS(M, k0, lo, hi, e0, ok)                                  \
    do {                                                                           \
        int cc_, ck_, ce_;                                                         \
        for (cc_ = (lo); cc_ < (hi); ++cc_) {                                      \
            nmpc_real acc_[NMPC_QP_NM - (e0)], piv_, r_, ir_, floor_;              \
            for (ce_ = 0; ce_ < NMPC_QP_NM - (e0); ++ce_)                          \
                acc_[ce_] = (M)[cc_][(e0) + ce_];                                  \
            for (ck_ = (k0); ck_ < cc_; ++ck_) {                                   \
                const nmpc_real f_ = (M)[ck_][cc_];                                \
                for (ce_ = 0; ce_ < NMPC_QP_NM - (e0); ++ce_)                      \
                    acc_[ce_] -= f_ * (M)[ck_][(e0) + ce_];                        \
            }                                                                      \
            floor_ = NMPC_QP_PIVOT_FLOOR * (1 + NMPC_FABS((M)[cc_][cc_]));         \
            piv_ = acc_[cc_ - (e0)];                                               \
            if (!(piv_ - piv_ == 0))                                               \
                (ok) = 0;                                                          \
            if (!(piv_ > floor_))                                                  \
                piv_ = floor_;                                                     \
            r_ = NMPC_SQRT(piv_);                                                  \
            ir_ = 1 / r_;                                                          \
            (M)[cc_][cc_] = r_;                                                    \
            for (ce_ = cc_ + 1; ce_ < NMPC_QP_NM; ++ce_)                           \
                (M)[cc_][ce_] = acc_[ce_ - (e0)] * ir_;                            \
        }                                                                          \
    } while (0)

static int cholesky_upper(nmpc_real M[NMPC_QP_NM][NMPC_QP_NM], int k0, int ncols)
{
    int ok = 1;
    const int n1 = ncols < NMPC_RIC_Q1 ? ncols : NMPC_RIC_Q1, n2 = ncols < NMPC_RIC_Q2 ? ncols : NMPC_RIC_Q2;
    const int n3 = ncols < NMPC_RIC_Q3 ? ncols : NMPC_RIC_Q3;
    NMPC_RIC_CHOL_ROWS(M, k0, k0, n1, 0, ok);
    NMPC_RIC_CHOL_ROWS(M, k0, k0 > n1 ? k0 : n1, n2, NMPC_RIC_Q1, ok);
    NMPC_RIC_CHOL_ROWS(M, k0, k0 > n2 ? k0 : n2, n3, NMPC_RIC_Q2, ok);
    NMPC_RIC_CHOL_ROWS(M, k0, k0 > n3 ? k0 : n3, ncols, NMPC_RIC_Q3, ok);
    return ok;
}

static void barrier_weights(nmpc_qp *qp);

/* M += w x x' for the rank updates below: rows 0..ncols-1 of M, the columns c0..NM-1 of each, c0 = 0
 * for the first NMPC_RIC_HALF rows and NMPC_RIC_HALF for the others, so that every inner loop runs a
 * fixed length along a contiguous row (the columns left of the diagonal are summed too and never read:
 * the factor is the upper triangle). Zeros of x are skipped (an input's bounds have two entries). A
 * macro on the local arrays of ipm_factorize: a function's pointers would have to be assumed to
 * overlap, and its loops kept scalar. */
#define NMPC_RIC_HALF ((NMPC_QP_NM / 2) & ~1)
#define NMPC_RIC_RANK1(M, w, x, ncols, width)                                \
    do {                                                                     \
        int ra_, rc_;                                                        \
        for (ra_ = 0; ra_ < (ncols) && ra_ < NMPC_RIC_HALF; ++ra_) {         \
            const nmpc_real rf_ = (w) * (x)[ra_];                            \
            if (rf_ == 0)                                                    \
                continue;                                                    \
            for (rc_ = 0; rc_ < (width); ++rc_)                              \
                (M)[ra_][rc_] += rf_ * (x)[rc_];                             \
        }                                                                    \
        for (ra_ = NMPC_RIC_HALF; ra_ < (ncols); ++ra_) {                    \
            const nmpc_real rf_ = (w) * (x)[ra_];                            \
            if (rf_ == 0)                                                    \
                continue;                                                    \
            for (rc_ = NMPC_RIC_HALF; rc_ < (width); ++rc_)                  \
                (M)[ra_][rc_] += rf_ * (x)[rc_];                             \
        }                                                                    \
    } while (0)

/* rows lo..hi-1 of M, the columns e0..NM-1 of each: M += sum_e w[e] x_e x_e' over the nx rows x_e, each
 * row summed in a local array over e in order; zeros of w[e] x_e[row] are skipped */
#define NMPC_RIC_LIGHT_ROWS(M, w, x, nx, lo, hi, e0)                         \
    do {                                                                     \
        int la_, le_, lc_;                                                   \
        for (la_ = (lo); la_ < (hi); ++la_) {                                \
            nmpc_real lr_[NMPC_QP_NM - (e0)];                                \
            for (lc_ = 0; lc_ < NMPC_QP_NM - (e0); ++lc_)                    \
                lr_[lc_] = (M)[la_][(e0) + lc_];                             \
            for (le_ = 0; le_ < (nx); ++le_) {                               \
                const nmpc_real lf_ = (w)[le_] * (x)[le_][la_];              \
                if (lf_ == 0)                                                \
                    continue;                                                \
                for (lc_ = 0; lc_ < NMPC_QP_NM - (e0); ++lc_)                \
                    lr_[lc_] += lf_ * (x)[le_][(e0) + lc_];                  \
            }                                                                \
            for (lc_ = 0; lc_ < NMPC_QP_NM - (e0); ++lc_)                    \
                (M)[la_][(e0) + lc_] = lr_[lc_];                             \
        }                                                                    \
    } while (0)

/* U = Rzz [B A] on the columns < width (Rzz upper, zero below its diagonal); the loops ordered so that
 * the inner one runs along a row of U and of [B A] and no sum is reassociated */
#define NMPC_RIC_TRMM(U, Rn, BA, width)                                      \
    do {                                                                     \
        int ta_, te_, tc_;                                                   \
        for (te_ = 0; te_ < NMPC_NZ; ++te_)                                  \
            for (tc_ = 0; tc_ < (width); ++tc_)                              \
                (U)[te_][tc_] = 0;                                           \
        for (ta_ = 0; ta_ < NMPC_NZ; ++ta_)                                  \
            for (te_ = 0; te_ <= ta_; ++te_) {                               \
                const nmpc_real tf_ = (Rn)[NMPC_NU + te_][NMPC_NU + ta_];    \
                for (tc_ = 0; tc_ < (width); ++tc_)                          \
                    (U)[te_][tc_] += tf_ * (BA)[ta_][tc_];                   \
            }                                                                \
    } while (0)

/* The du augmentation (z = [x; yf; up], up the last NU entries, up+ = up + du): every row of z+ depends
 * on up + du, so B_i = A_i E (E: the up columns of the identity), and A_i's up rows are unit rows. Then
 * [B A] = A [E I] and [B A]' P [B A] = T' G T with G = U_A'U_A, U_A = Rzz A (NZ columns instead of
 * NU + NZ), and A's unit rows enter U_A without products. ipm_start checks this structure exactly once
 * per solve (riccati.du_struct); any other QP takes the general products. */
#define NMPC_RIC_IU (NMPC_NZ - NMPC_NU)
#define NMPC_RIC_GH ((NMPC_NZ / 2) & ~1)

static int has_du_structure(const nmpc_qp *qp)
{
#if NMPC_NZ < NMPC_NU
    (void)qp;
    return 0;
#else
    int i, a, c;
    for (i = 0; i < NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a) {
            for (c = 0; c < NMPC_NU; ++c)
                if (!(qp->B[i][a][c] == qp->A[i][a][NMPC_RIC_IU + c]))
                    return 0;
            if (a >= NMPC_RIC_IU)
                for (c = 0; c < NMPC_NZ; ++c)
                    if (!(qp->A[i][a][c] == (c == a ? (nmpc_real)1 : (nmpc_real)0)))
                        return 0;
        }
    return 1;
#endif
}

/* the barrier weights of the iterate, and the factorisation of the Newton matrix (nmpc_ipm_core.c).
 * Each stage is built and factored in local arrays and then stored. */
static int ipm_factorize(nmpc_qp *qp)
{
    int i, j, a, c, e, nh, nl;
    nmpc_real BA[NMPC_NZ][NMPC_QP_NM], U[NMPC_NZ][NMPC_QP_NM], M[NMPC_QP_NM][NMPC_QP_NM];
    nmpc_real G[NMPC_NZ][NMPC_NZ], P[NMPC_NZ][NMPC_NZ];
    nmpc_real X[NMPC_NG][NMPC_QP_NM], Xl[NMPC_NG][NMPC_QP_NM], dl[NMPC_NG]; /* a stage's heavy and light rows */
    if (!qp->riccati.qn_ok)
        return 0;
    barrier_weights(qp);
    for (i = NMPC_N - 1; i >= 0; --i) {
        const nmpc_real(*Rn)[NMPC_QP_NM] = (const nmpc_real(*)[NMPC_QP_NM])qp->riccati.Rm[i + 1];
        const int ncols = i == 0 ? NMPC_NU : NMPC_QP_NM; /* P_0 is not needed */
        const int structured = qp->riccati.du_struct && i > 0;
        /* M = H, ordered [u; z] (all of it: the rank updates sum whole rows) */
        for (a = 0; a < NMPC_NU; ++a) {
            for (c = 0; c < NMPC_NU; ++c)
                M[a][c] = qp->R[i][a][c];
            for (c = 0; c < NMPC_NZ; ++c) {
                M[a][NMPC_NU + c] = qp->S[i][a][c];
                M[NMPC_NU + c][a] = qp->S[i][a][c];
            }
        }
        for (a = 0; a < NMPC_NZ; ++a)
            for (c = 0; c < NMPC_NZ; ++c)
                M[NMPC_NU + a][NMPC_NU + c] = qp->Q[i][a][c];
        if (structured) {
            /* U_A = Rzz A (A's dense rows, then its unit rows) and G = U_A'U_A (upper: rows < GH over
             * all columns, the others from GH on), each row summed in a local array over the rows of
             * the product in order (kept in registers; G's row as the rank updates U_A[e]'U_A[e] in
             * turn would give it) */
            for (e = 0; e < NMPC_NZ; ++e) {
                nmpc_real u[NMPC_NZ];
                for (c = 0; c < NMPC_NZ; ++c)
                    u[c] = 0;
                for (a = e; a < NMPC_RIC_IU; ++a) {
                    const nmpc_real f = Rn[NMPC_NU + e][NMPC_NU + a];
                    for (c = 0; c < NMPC_NZ; ++c)
                        u[c] += f * qp->A[i][a][c];
                }
                for (a = e > NMPC_RIC_IU ? e : NMPC_RIC_IU; a < NMPC_NZ; ++a)
                    u[a] += Rn[NMPC_NU + e][NMPC_NU + a];
                for (c = 0; c < NMPC_NZ; ++c)
                    U[e][c] = u[c];
            }
            for (a = 0; a < NMPC_RIC_GH; ++a) {
                nmpc_real g[NMPC_NZ];
                for (c = 0; c < NMPC_NZ; ++c)
                    g[c] = 0;
                for (e = 0; e < NMPC_NZ; ++e) {
                    const nmpc_real f = U[e][a];
                    for (c = 0; c < NMPC_NZ; ++c)
                        g[c] += f * U[e][c];
                }
                for (c = 0; c < NMPC_NZ; ++c)
                    G[a][c] = g[c];
            }
            for (a = NMPC_RIC_GH; a < NMPC_NZ; ++a) {
                nmpc_real g[NMPC_NZ - NMPC_RIC_GH];
                for (c = 0; c < NMPC_NZ - NMPC_RIC_GH; ++c)
                    g[c] = 0;
                for (e = 0; e < NMPC_NZ; ++e) {
                    const nmpc_real f = U[e][a];
                    for (c = 0; c < NMPC_NZ - NMPC_RIC_GH; ++c)
                        g[c] += f * U[e][NMPC_RIC_GH + c];
                }
                for (c = 0; c < NMPC_NZ - NMPC_RIC_GH; ++c)
                    G[a][NMPC_RIC_GH + c] = g[c];
            }
            for (a = 0; a < NMPC_NZ; ++a)
                for (c = a; c < NMPC_NZ; ++c)
                    M[NMPC_NU + a][NMPC_NU + c] += G[a][c];
            for (a = 0; a < NMPC_NU; ++a) {
                for (c = 0; c < NMPC_NZ; ++c)
                    M[a][NMPC_NU + c] += c < NMPC_RIC_IU + a ? G[c][NMPC_RIC_IU + a] : G[NMPC_RIC_IU + a][c];
                for (c = a; c < NMPC_NU; ++c)
                    M[a][c] += G[NMPC_RIC_IU + a][NMPC_RIC_IU + c];
            }
        } else {
            for (a = 0; a < NMPC_NZ; ++a) {
                for (c = 0; c < NMPC_NU; ++c)
                    BA[a][c] = qp->B[i][a][c];
                for (c = 0; c < NMPC_NZ; ++c)
                    BA[a][NMPC_NU + c] = qp->A[i][a][c];
            }
            /* U = Rzz [B A], Rzz the factor of P_{i+1}; at stage 0 only Ruu is needed (P_0 is not, and
             * ddz_0 = 0 leaves Ruz unused), so only the input columns */
            if (i == 0) {
                NMPC_RIC_TRMM(U, Rn, BA, NMPC_NU);
                for (e = 0; e < NMPC_NZ; ++e)
                    NMPC_RIC_RANK1(M, (nmpc_real)1, U[e], NMPC_NU, NMPC_NU);
            } else {
                NMPC_RIC_TRMM(U, Rn, BA, NMPC_QP_NM);
                for (e = 0; e < NMPC_NZ; ++e)
                    NMPC_RIC_RANK1(M, (nmpc_real)1, U[e], NMPC_QP_NM, NMPC_QP_NM);
            }
        }
        /* barrier terms of the rows: (d_lg + d_ug) [D C]'[D C]. Rows with d <= NMPC_QP_DSPLIT are added
         * to M; heavier ones (active rows near the solution, d up to 1e12) would swamp M in rounding (in
         * float all of M's other digits), so they are kept as rows sqrt(d) [D C] of X and enter the
         * factor below by an orthogonal update, as in the condensed method (nmpc_qp_condensed.c) */
        nh = nl = 0;
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real d = qp->riccati.d_lg[i][j] + qp->riccati.d_ug[i][j];
            nmpc_real *row;
            if (d == 0)
                continue;
            row = d > NMPC_QP_DSPLIT ? X[nh] : Xl[nl];
            for (c = 0; c < NMPC_NU; ++c)
                row[c] = qp->D[i][j][c];
            for (c = 0; c < NMPC_NZ; ++c)
                row[NMPC_NU + c] = qp->C[i][j][c];
            if (d > NMPC_QP_DSPLIT) {
                const nmpc_real sd = NMPC_SQRT(d);
                if (!(d - d == 0))
                    return 0;
                for (c = 0; c < NMPC_QP_NM; ++c)
                    row[c] *= sd;
                ++nh;
            } else {
                dl[nl++] = d;
            }
        }
        /* M += the light rows' d x x', row by row in a local array (the sums of the rank updates one
         * after the other) */
        NMPC_RIC_LIGHT_ROWS(M, dl, Xl, nl, 0, ncols < NMPC_RIC_HALF ? ncols : NMPC_RIC_HALF, 0);
        NMPC_RIC_LIGHT_ROWS(M, dl, Xl, nl, NMPC_RIC_HALF, ncols, NMPC_RIC_HALF);
        if (!cholesky_upper(M, 0, ncols))
            return 0;
        /* the heavy rows: R'R + X'X (at stage 0 only the input rows are needed) */
        householder_update_upper(M, X, nh, ncols);
        for (c = 0; c < ncols; ++c) {
            qp->riccati.iRd[i][c] = 1 / M[c][c];
            for (a = 0; a < c; ++a)
                M[c][a] = 0; /* the products with R run whole rows */
            for (a = NMPC_NU; a < NMPC_QP_NM && i == 0; ++a)
                M[c][a] = 0; /* Ruz of stage 0 is not formed; ddz_0 = 0 meets it */
        }
        for (a = 0; a < ncols; ++a)
            for (c = 0; c < NMPC_QP_NM; ++c)
                qp->riccati.Rm[i][a][c] = M[a][c];
        if (i == 0)
            continue;
        /* P_i = Rzz'Rzz, one row of P at a time, each summed over e in order (no sum reassociated): the
         * upper triangle (rows < GH over all columns, the others from GH on), then its mirror, which
         * is the same sums (Rzz is zero below its diagonal) */
        for (a = 0; a < NMPC_RIC_GH; ++a) {
            nmpc_real pr[NMPC_NZ];
            for (c = 0; c < NMPC_NZ; ++c)
                pr[c] = 0;
            for (e = 0; e <= a; ++e) {
                const nmpc_real f = M[NMPC_NU + e][NMPC_NU + a];
                for (c = 0; c < NMPC_NZ; ++c)
                    pr[c] += f * M[NMPC_NU + e][NMPC_NU + c];
            }
            for (c = 0; c < NMPC_NZ; ++c)
                P[a][c] = pr[c];
        }
        for (a = NMPC_RIC_GH; a < NMPC_NZ; ++a) {
            nmpc_real pr[NMPC_NZ - NMPC_RIC_GH];
            for (c = 0; c < NMPC_NZ - NMPC_RIC_GH; ++c)
                pr[c] = 0;
            for (e = 0; e <= a; ++e) {
                const nmpc_real f = M[NMPC_NU + e][NMPC_NU + a];
                for (c = 0; c < NMPC_NZ - NMPC_RIC_GH; ++c)
                    pr[c] += f * M[NMPC_NU + e][NMPC_NU + NMPC_RIC_GH + c];
            }
            for (c = 0; c < NMPC_NZ - NMPC_RIC_GH; ++c)
                P[a][NMPC_RIC_GH + c] = pr[c];
        }
        for (a = 0; a < NMPC_NZ; ++a)
            for (c = 0; c < NMPC_NZ; ++c)
                qp->riccati.P[i][a][c] = c >= a ? P[a][c] : P[c][a];
    }
    return 1;
}

/* y = P x + r along the rows of P (symmetric); summed in a local array, which nothing can overlap */
static void p_times(const nmpc_real P[NMPC_NZ][NMPC_NZ], const nmpc_real x[NMPC_NZ], const nmpc_real r[NMPC_NZ], nmpc_real y[NMPC_NZ])
{
    int a, c;
    nmpc_real t[NMPC_NZ];
    for (a = 0; a < NMPC_NZ; ++a)
        t[a] = r[a];
    for (c = 0; c < NMPC_NZ; ++c) {
        const nmpc_real f = x[c];
        for (a = 0; a < NMPC_NZ; ++a)
            t[a] += P[c][a] * f;
    }
    for (a = 0; a < NMPC_NZ; ++a)
        y[a] = t[a];
}

/* y = A dz + B du + r along the rows of [B A]' (summed locally, as p_times) */
static void dynamics_times(const nmpc_real BAt[NMPC_QP_NM][NMPC_NZ], const nmpc_real du[NMPC_NU], const nmpc_real dz[NMPC_NZ],
                           const nmpc_real r[NMPC_NZ], nmpc_real y[NMPC_NZ])
{
    int a, c;
    nmpc_real t[NMPC_NZ];
    for (a = 0; a < NMPC_NZ; ++a)
        t[a] = r[a];
    for (c = 0; c < NMPC_NU; ++c) {
        const nmpc_real f = du[c];
        for (a = 0; a < NMPC_NZ; ++a)
            t[a] += BAt[c][a] * f;
    }
    for (c = 0; c < NMPC_NZ; ++c) {
        const nmpc_real f = dz[c];
        for (a = 0; a < NMPC_NZ; ++a)
            t[a] += BAt[NMPC_NU + c][a] * f;
    }
    for (a = 0; a < NMPC_NZ; ++a)
        y[a] = t[a];
}

/* Solve with the current factorisation for gradients (gz, gu) and dynamics offsets r_dyn:
 * backward  p_N = gz_N;  w = P_{i+1} r_dyn + p_{i+1},  [g_u; g_z] = [gu; gz] + [B A]'w,
 *           l = Ruu^{-T} g_u,  p_i = g_z - Ruz' l
 * forward   ddz_0 = 0,  ddu = -Ruu^{-1} (l + Ruz ddz),  ddz_{i+1} = A ddz + B ddu + r_dyn,
 *           (pi_i = P_{i+1} ddz_{i+1} + p_{i+1} in ipm_take_step). */
static void lq_solve(nmpc_qp *qp)
{
    int i, a, c;
    for (a = 0; a < NMPC_NZ; ++a)
        qp->riccati.p[NMPC_N][a] = qp->riccati.gz[NMPC_N][a];
    for (i = NMPC_N - 1; i >= 0; --i) {
        const nmpc_real(*R)[NMPC_QP_NM] = (const nmpc_real(*)[NMPC_QP_NM])qp->riccati.Rm[i];
        nmpc_real w[NMPC_NZ], gu[NMPC_NU], gz[NMPC_NZ];
        nmpc_real *l = qp->riccati.l[i];
        p_times((const nmpc_real(*)[NMPC_NZ])qp->riccati.P[i + 1], qp->riccati.r_dyn[i], qp->riccati.p[i + 1], w);
        for (c = 0; c < NMPC_NU; ++c)
            gu[c] = qp->riccati.gu[i][c];
        for (c = 0; c < NMPC_NZ; ++c)
            gz[c] = qp->riccati.gz[i][c];
        for (a = 0; a < NMPC_NZ; ++a) {
            const nmpc_real f = w[a];
            for (c = 0; c < NMPC_NU; ++c)
                gu[c] += qp->B[i][a][c] * f;
            for (c = 0; c < NMPC_NZ; ++c)
                gz[c] += qp->A[i][a][c] * f;
        }
        for (a = 0; a < NMPC_NU; ++a) {
            nmpc_real s = gu[a];
            for (c = 0; c < a; ++c)
                s -= R[c][a] * l[c];
            l[a] = s * qp->riccati.iRd[i][a];
        }
        if (i == 0)
            break;
        for (a = 0; a < NMPC_NU; ++a)
            for (c = 0; c < NMPC_NZ; ++c)
                gz[c] -= R[a][NMPC_NU + c] * l[a];
        for (c = 0; c < NMPC_NZ; ++c)
            qp->riccati.p[i][c] = gz[c];
    }
    for (a = 0; a < NMPC_NZ; ++a)
        qp->riccati.ddz[0][a] = 0;
    for (i = 0; i < NMPC_N; ++i) {
        const nmpc_real(*R)[NMPC_QP_NM] = (const nmpc_real(*)[NMPC_QP_NM])qp->riccati.Rm[i];
        const nmpc_real *dz = qp->riccati.ddz[i];
        nmpc_real *du = qp->riccati.ddu[i];
        for (a = NMPC_NU - 1; a >= 0; --a) {
            nmpc_real s = qp->riccati.l[i][a];
            for (c = 0; c < NMPC_NZ; ++c)
                s += R[a][NMPC_NU + c] * dz[c];
            for (c = a + 1; c < NMPC_NU; ++c)
                s += R[a][c] * du[c];
            du[a] = -s * qp->riccati.iRd[i][a];
        }
        dynamics_times((const nmpc_real(*)[NMPC_NZ])qp->riccati.BAt[i], du, dz, qp->riccati.r_dyn[i], qp->riccati.ddz[i + 1]);
    }
}

/* ---- residuals of the KKT conditions at the current iterate ---- */

/* row value a'w of stage i, row j */
static nmpc_real row(nmpc_qp *qp, int i, int j, const nmpc_real z[NMPC_NZ], const nmpc_real u[NMPC_NU])
{
    int c;
    nmpc_real s = 0;
    for (c = 0; c < NMPC_NZ; ++c)
        s += qp->C[i][j][c] * z[c];
    for (c = 0; c < NMPC_NU; ++c)
        s += qp->D[i][j][c] * u[c];
    return s;
}

/* all NG row values of stage i at once, along the rows of [C D]' (the same sums as row(), each in the
 * order of its columns, but the rows side by side instead of one dependent chain after another) */
static void rows_times(const nmpc_qp *qp, int i, const nmpc_real z[NMPC_NZ], const nmpc_real u[NMPC_NU], nmpc_real v[NMPC_NG])
{
    int c, j;
    nmpc_real t[NMPC_NG];
    for (j = 0; j < NMPC_NG; ++j)
        t[j] = 0;
    for (c = 0; c < NMPC_QP_NM; ++c) {
        const nmpc_real f = c < NMPC_NZ ? z[c] : u[c - NMPC_NZ];
        for (j = 0; j < NMPC_NG; ++j)
            t[j] += qp->riccati.CDt[i][c][j] * f;
    }
    for (j = 0; j < NMPC_NG; ++j)
        v[j] = t[j];
}

/* max(m, |x|) without a branch (the signs of residuals are random: a branch mispredicts) */
static nmpc_real max_abs(nmpc_real m, nmpc_real x)
{
    x = NMPC_FABS(x);
    return x > m ? x : m;
}

/* Fills rd_*, r_dyn, rp_*, rs_*; returns mu. Multipliers of the rows enter the dual residual as
 * -[C D]'(lam_lg - lam_ug). */
static nmpc_real ipm_residuals(nmpc_qp *qp, int *n_ineq)
{
    int i, j, a, c, m = 0;
    nmpc_real comp = 0, rd = 0, rp = 0, rdyn = 0;
    for (i = 0; i <= NMPC_N; ++i) {
        nmpc_real s[NMPC_NZ], t[NMPC_NZ];
        /* Q dz along Q's rows (Q is symmetric) */
        for (a = 0; a < NMPC_NZ; ++a)
            s[a] = qp->q[i][a];
        for (c = 0; c < NMPC_NZ; ++c) {
            const nmpc_real f = qp->dz[i][c];
            for (a = 0; a < NMPC_NZ; ++a)
                s[a] += qp->Q[i][c][a] * f;
        }
        if (i < NMPC_N) {
            for (c = 0; c < NMPC_NU; ++c) {
                const nmpc_real f = qp->du[i][c];
                for (a = 0; a < NMPC_NZ; ++a)
                    s[a] += qp->S[i][c][a] * f;
            }
            for (j = 0; j < NMPC_NG; ++j) {
                const nmpc_real f = qp->lam_lg[i][j] - qp->lam_ug[i][j];
                for (a = 0; a < NMPC_NZ; ++a)
                    s[a] -= qp->C[i][j][a] * f;
            }
        }
        /* without the dynamics' multipliers: the LQ gradient (eliminate) */
        for (a = 0; a < NMPC_NZ; ++a)
            qp->riccati.rd_z0[i][a] = t[a] = s[a];
        if (i < NMPC_N)
            for (c = 0; c < NMPC_NZ; ++c) {
                const nmpc_real f = qp->pi[i][c];
                for (a = 0; a < NMPC_NZ; ++a)
                    t[a] += qp->A[i][c][a] * f;
            }
        for (a = 0; a < NMPC_NZ; ++a) {
            if (i > 0)
                t[a] -= qp->pi[i - 1][a];
            qp->riccati.rd_z[i][a] = t[a];
            if (i > 0) /* dz_0 is fixed: no stationarity condition */
                rd = max_abs(rd, t[a]);
        }
    }
    for (i = 0; i < NMPC_N; ++i) {
        nmpc_real s[NMPC_NU], rv[NMPC_NG];
        for (a = 0; a < NMPC_NU; ++a) {
            nmpc_real v = qp->r[i][a];
            for (c = 0; c < NMPC_NU; ++c)
                v += qp->R[i][a][c] * qp->du[i][c];
            for (c = 0; c < NMPC_NZ; ++c)
                v += qp->S[i][a][c] * qp->dz[i][c];
            s[a] = v;
        }
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real f = qp->lam_lg[i][j] - qp->lam_ug[i][j];
            for (a = 0; a < NMPC_NU; ++a)
                s[a] -= qp->D[i][j][a] * f;
        }
        for (a = 0; a < NMPC_NU; ++a)
            qp->riccati.rd_u0[i][a] = s[a];
        for (c = 0; c < NMPC_NZ; ++c) {
            const nmpc_real f = qp->pi[i][c];
            for (a = 0; a < NMPC_NU; ++a)
                s[a] += qp->B[i][c][a] * f;
        }
        for (a = 0; a < NMPC_NU; ++a) {
            qp->riccati.rd_u[i][a] = s[a];
            rd = max_abs(rd, s[a]);
        }
        {
            nmpc_real bz[NMPC_NZ];
            for (a = 0; a < NMPC_NZ; ++a)
                bz[a] = qp->b[i][a] - qp->dz[i + 1][a];
            dynamics_times((const nmpc_real(*)[NMPC_NZ])qp->riccati.BAt[i], qp->du[i], qp->dz[i], bz, qp->riccati.r_dyn[i]);
            for (a = 0; a < NMPC_NZ; ++a)
                rdyn = max_abs(rdyn, qp->riccati.r_dyn[i][a]);
        }
        rows_times(qp, i, qp->dz[i], qp->du[i], rv);
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real v = rv[j];
            qp->riccati.rp_lg[i][j] = qp->riccati.rp_ug[i][j] = qp->riccati.rs_l[i][j] = qp->riccati.rs_u[i][j] = 0;
            if (qp->has_lg[i][j]) {
                qp->riccati.rp_lg[i][j] = v - qp->lg[i][j] + qp->sl[i][j] - qp->riccati.t_lg[i][j];
                rp = max_abs(rp, qp->riccati.rp_lg[i][j]);
                comp += qp->riccati.t_lg[i][j] * qp->lam_lg[i][j];
                ++m;
                if (qp->soft[i][j]) {
                    qp->riccati.rs_l[i][j] = qp->Zl[i][j] * qp->sl[i][j] + qp->zl[i][j] - qp->lam_lg[i][j] - qp->riccati.lam_sl[i][j];
                    rd = max_abs(rd, qp->riccati.rs_l[i][j]);
                    comp += qp->sl[i][j] * qp->riccati.lam_sl[i][j];
                    ++m;
                }
            }
            if (qp->has_ug[i][j]) {
                qp->riccati.rp_ug[i][j] = qp->ug[i][j] - v + qp->su[i][j] - qp->riccati.t_ug[i][j];
                rp = max_abs(rp, qp->riccati.rp_ug[i][j]);
                comp += qp->riccati.t_ug[i][j] * qp->lam_ug[i][j];
                ++m;
                if (qp->soft[i][j]) {
                    qp->riccati.rs_u[i][j] = qp->Zu[i][j] * qp->su[i][j] + qp->zu[i][j] - qp->lam_ug[i][j] - qp->riccati.lam_su[i][j];
                    rd = max_abs(rd, qp->riccati.rs_u[i][j]);
                    comp += qp->su[i][j] * qp->riccati.lam_su[i][j];
                    ++m;
                }
            }
        }
    }
    qp->res_dual = rd;
    qp->res_primal = rp;
    qp->res_dynamics = rdyn;
    *n_ineq = m;
    qp->mu = m > 0 ? comp / m : 0;
    return qp->mu;
}

/* ---- steps 1 and 3: elimination of the inequality variables ----
 * Lower side of row j (upper: the same with a -> -a, lg -> ug, sl -> su):
 *   dt = a'dw + ds + rp,  dlam = -(rc + lam dt) / t,  ds from the slack's stationarity:
 *   ds = -(d a'dw + e) / den,  den = Z + d + lam_s/s,  e = rs + rc/t + d rp + rc_s/s,  d = lam/t.
 * The row then contributes d_eff a a' (d_eff = d (Z + lam_s/s) / den; d for hard rows) to the Hessian
 * and a h (h = rc/t + d rp - d e/den; rc/t + d rp for hard rows) to the gradient. */
/* t, s and lam are the same for predictor and corrector: their reciprocals and the barrier weights
 * d are taken once per iteration; eliminate() then multiplies */
static void barrier_weights(nmpc_qp *qp)
{
    int i, j;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            qp->riccati.d_lg[i][j] = qp->riccati.d_ug[i][j] = 0;
            if (qp->has_lg[i][j]) {
                const nmpc_real it = 1 / qp->riccati.t_lg[i][j], d = qp->lam_lg[i][j] * it;
                qp->riccati.it_lg[i][j] = it;
                qp->riccati.d_lg[i][j] = d;
                if (qp->soft[i][j]) {
                    const nmpc_real is = 1 / qp->sl[i][j], ds = qp->riccati.lam_sl[i][j] * is;
                    const nmpc_real iden = 1 / (qp->Zl[i][j] + d + ds);
                    qp->riccati.is_l[i][j] = is;
                    qp->riccati.iden_l[i][j] = iden;
                    qp->riccati.d_lg[i][j] = d * (qp->Zl[i][j] + ds) * iden;
                }
            }
            if (qp->has_ug[i][j]) {
                const nmpc_real it = 1 / qp->riccati.t_ug[i][j], d = qp->lam_ug[i][j] * it;
                qp->riccati.it_ug[i][j] = it;
                qp->riccati.d_ug[i][j] = d;
                if (qp->soft[i][j]) {
                    const nmpc_real is = 1 / qp->su[i][j], ds = qp->riccati.lam_su[i][j] * is;
                    const nmpc_real iden = 1 / (qp->Zu[i][j] + d + ds);
                    qp->riccati.is_u[i][j] = is;
                    qp->riccati.iden_u[i][j] = iden;
                    qp->riccati.d_ug[i][j] = d * (qp->Zu[i][j] + ds) * iden;
                }
            }
        }
}

static void eliminate(nmpc_qp *qp)
{
    int i, j, a;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            qp->riccati.h_lg[i][j] = qp->riccati.h_ug[i][j] = 0;
            if (qp->has_lg[i][j]) {
                const nmpc_real it = qp->riccati.it_lg[i][j], d = qp->lam_lg[i][j] * it;
                nmpc_real h = qp->riccati.rc_lg[i][j] * it + d * qp->riccati.rp_lg[i][j];
                if (qp->soft[i][j]) {
                    const nmpc_real e = qp->riccati.rs_l[i][j] + h + qp->riccati.rc_sl[i][j] * qp->riccati.is_l[i][j];
                    qp->riccati.e_l[i][j] = e;
                    h -= d * e * qp->riccati.iden_l[i][j];
                }
                qp->riccati.h_lg[i][j] = h;
            }
            if (qp->has_ug[i][j]) {
                const nmpc_real it = qp->riccati.it_ug[i][j], d = qp->lam_ug[i][j] * it;
                nmpc_real h = qp->riccati.rc_ug[i][j] * it + d * qp->riccati.rp_ug[i][j];
                if (qp->soft[i][j]) {
                    const nmpc_real e = qp->riccati.rs_u[i][j] + h + qp->riccati.rc_su[i][j] * qp->riccati.is_u[i][j];
                    qp->riccati.e_u[i][j] = e;
                    h -= d * e * qp->riccati.iden_u[i][j];
                }
                qp->riccati.h_ug[i][j] = h;
            }
        }
    /* LQ gradient: dual residual without the dynamics multipliers (the LQ returns pi itself) plus the
     * rows' constant parts; the LQ's dynamics offsets are the current dynamics residuals. */
    for (i = 0; i <= NMPC_N; ++i) {
        for (a = 0; a < NMPC_NZ; ++a)
            qp->riccati.gz[i][a] = qp->riccati.rd_z0[i][a];
        if (i == NMPC_N)
            break;
        for (a = 0; a < NMPC_NU; ++a)
            qp->riccati.gu[i][a] = qp->riccati.rd_u0[i][a];
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real f = qp->riccati.h_lg[i][j] - qp->riccati.h_ug[i][j];
            for (a = 0; a < NMPC_NZ; ++a)
                qp->riccati.gz[i][a] += qp->C[i][j][a] * f;
            for (a = 0; a < NMPC_NU; ++a)
                qp->riccati.gu[i][a] += qp->D[i][j][a] * f;
        }
    }
}

/* The gradient above must be relative to dw = 0 of the current iterate: the LQ's Hessian (with barrier
 * weights) times dw is accounted for by the Riccati recursion itself. Recover the inequality variables
 * from ddz, ddu and return the largest step in (0, 1] that keeps t, lam, s, lam_s positive. */
static nmpc_real recover(nmpc_qp *qp)
{
    int i, j;
    nmpc_real alpha = 1;
    /* (a division only where a variable limits the step further; the sign of the step is taken
     * without a branch, which would mispredict) */
#define NMPC_QP_LIMIT(x, dx)                                   \
    do {                                                           \
        const nmpc_real nd_ = (dx) < 0 ? -(dx) : 0;                \
        if (NMPC_QP_TAU * (x) < alpha * nd_)                       \
            alpha = NMPC_QP_TAU * (x) / nd_;                       \
    } while (0)
    for (i = 0; i < NMPC_N; ++i) {
        nmpc_real rv[NMPC_NG];
        rows_times(qp, i, qp->riccati.ddz[i], qp->riccati.ddu[i], rv);
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real ad = rv[j];
            if (qp->has_lg[i][j]) {
                const nmpc_real it = qp->riccati.it_lg[i][j], d = qp->lam_lg[i][j] * it;
                qp->riccati.dsl[i][j] = 0;
                if (qp->soft[i][j]) {
                    qp->riccati.dsl[i][j] = -(d * ad + qp->riccati.e_l[i][j]) * qp->riccati.iden_l[i][j];
                    qp->riccati.dlam_sl[i][j] = -(qp->riccati.rc_sl[i][j] + qp->riccati.lam_sl[i][j] * qp->riccati.dsl[i][j]) * qp->riccati.is_l[i][j];
                    NMPC_QP_LIMIT(qp->sl[i][j], qp->riccati.dsl[i][j]);
                    NMPC_QP_LIMIT(qp->riccati.lam_sl[i][j], qp->riccati.dlam_sl[i][j]);
                }
                qp->riccati.dt_lg[i][j] = ad + qp->riccati.dsl[i][j] + qp->riccati.rp_lg[i][j];
                qp->riccati.dlam_lg[i][j] = -(qp->riccati.rc_lg[i][j] + qp->lam_lg[i][j] * qp->riccati.dt_lg[i][j]) * it;
                NMPC_QP_LIMIT(qp->riccati.t_lg[i][j], qp->riccati.dt_lg[i][j]);
                NMPC_QP_LIMIT(qp->lam_lg[i][j], qp->riccati.dlam_lg[i][j]);
            }
            if (qp->has_ug[i][j]) {
                const nmpc_real it = qp->riccati.it_ug[i][j], d = qp->lam_ug[i][j] * it;
                qp->riccati.dsu[i][j] = 0;
                if (qp->soft[i][j]) {
                    qp->riccati.dsu[i][j] = -(d * (-ad) + qp->riccati.e_u[i][j]) * qp->riccati.iden_u[i][j];
                    qp->riccati.dlam_su[i][j] = -(qp->riccati.rc_su[i][j] + qp->riccati.lam_su[i][j] * qp->riccati.dsu[i][j]) * qp->riccati.is_u[i][j];
                    NMPC_QP_LIMIT(qp->su[i][j], qp->riccati.dsu[i][j]);
                    NMPC_QP_LIMIT(qp->riccati.lam_su[i][j], qp->riccati.dlam_su[i][j]);
                }
                qp->riccati.dt_ug[i][j] = -ad + qp->riccati.dsu[i][j] + qp->riccati.rp_ug[i][j];
                qp->riccati.dlam_ug[i][j] = -(qp->riccati.rc_ug[i][j] + qp->lam_ug[i][j] * qp->riccati.dt_ug[i][j]) * it;
                NMPC_QP_LIMIT(qp->riccati.t_ug[i][j], qp->riccati.dt_ug[i][j]);
                NMPC_QP_LIMIT(qp->lam_ug[i][j], qp->riccati.dlam_ug[i][j]);
            }
        }
    }
#undef NMPC_QP_LIMIT
    return alpha;
}

/* complementarity targets: rc = t lam + (second-order term) - sigma mu */
static void ipm_set_rc(nmpc_qp *qp, nmpc_real sigma_mu, int corrector)
{
    int i, j;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            qp->riccati.rc_lg[i][j] = qp->riccati.t_lg[i][j] * qp->lam_lg[i][j] - sigma_mu;
            qp->riccati.rc_ug[i][j] = qp->riccati.t_ug[i][j] * qp->lam_ug[i][j] - sigma_mu;
            qp->riccati.rc_sl[i][j] = qp->sl[i][j] * qp->riccati.lam_sl[i][j] - sigma_mu;
            qp->riccati.rc_su[i][j] = qp->su[i][j] * qp->riccati.lam_su[i][j] - sigma_mu;
            if (corrector) {
                qp->riccati.rc_lg[i][j] += qp->riccati.dt_lg[i][j] * qp->riccati.dlam_lg[i][j];
                qp->riccati.rc_ug[i][j] += qp->riccati.dt_ug[i][j] * qp->riccati.dlam_ug[i][j];
                qp->riccati.rc_sl[i][j] += qp->riccati.dsl[i][j] * qp->riccati.dlam_sl[i][j];
                qp->riccati.rc_su[i][j] += qp->riccati.dsu[i][j] * qp->riccati.dlam_su[i][j];
            }
        }
}

/* complementarity after a step alpha along the current direction */
static nmpc_real ipm_mu_after(nmpc_qp *qp, nmpc_real alpha, int m)
{
    int i, j;
    nmpc_real s = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            if (qp->has_lg[i][j]) {
                s += (qp->riccati.t_lg[i][j] + alpha * qp->riccati.dt_lg[i][j]) * (qp->lam_lg[i][j] + alpha * qp->riccati.dlam_lg[i][j]);
                if (qp->soft[i][j])
                    s += (qp->sl[i][j] + alpha * qp->riccati.dsl[i][j]) * (qp->riccati.lam_sl[i][j] + alpha * qp->riccati.dlam_sl[i][j]);
            }
            if (qp->has_ug[i][j]) {
                s += (qp->riccati.t_ug[i][j] + alpha * qp->riccati.dt_ug[i][j]) * (qp->lam_ug[i][j] + alpha * qp->riccati.dlam_ug[i][j]);
                if (qp->soft[i][j])
                    s += (qp->su[i][j] + alpha * qp->riccati.dsu[i][j]) * (qp->riccati.lam_su[i][j] + alpha * qp->riccati.dlam_su[i][j]);
            }
        }
    return m > 0 ? s / m : 0;
}

static void ipm_take_step(nmpc_qp *qp, nmpc_real alpha)
{
    int i, j, a;
    for (i = 0; i <= NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a)
            qp->dz[i][a] += alpha * qp->riccati.ddz[i][a];
    for (i = 0; i < NMPC_N; ++i) {
        for (a = 0; a < NMPC_NU; ++a)
            qp->du[i][a] += alpha * qp->riccati.ddu[i][a];
        /* the direction's multipliers pi_i = P_{i+1} ddz_{i+1} + p_{i+1}, for the direction taken only */
        p_times((const nmpc_real(*)[NMPC_NZ])qp->riccati.P[i + 1], qp->riccati.ddz[i + 1], qp->riccati.p[i + 1], qp->riccati.pi_new[i]);
        for (a = 0; a < NMPC_NZ; ++a)
            qp->pi[i][a] += alpha * (qp->riccati.pi_new[i][a] - qp->pi[i][a]);
        for (j = 0; j < NMPC_NG; ++j) {
            qp->riccati.t_lg[i][j] += alpha * qp->riccati.dt_lg[i][j];
            qp->lam_lg[i][j] += alpha * qp->riccati.dlam_lg[i][j];
            qp->riccati.t_ug[i][j] += alpha * qp->riccati.dt_ug[i][j];
            qp->lam_ug[i][j] += alpha * qp->riccati.dlam_ug[i][j];
            qp->sl[i][j] += alpha * qp->riccati.dsl[i][j];
            qp->riccati.lam_sl[i][j] += alpha * qp->riccati.dlam_sl[i][j];
            qp->su[i][j] += alpha * qp->riccati.dsu[i][j];
            qp->riccati.lam_su[i][j] += alpha * qp->riccati.dlam_su[i][j];
        }
    }
}

/* Start: primal zero (except the fixed dz_0); sides that do not exist keep t = lam = 0 and are skipped
 * everywhere.
 * Cold (warm_start = 0): slacks at max(1, margin) (a soft side's margin counts its slack s = 1),
 * multipliers 1.
 * Warm (warm_start = 1): the multipliers and soft slacks are those found in lam_lg, lam_ug, sl, su (the
 * previous solve's, or the caller's), the soft slacks' multipliers those that make their stationarity
 * hold (lam_s = Z s + z - lam), and t the margin plus s; every one floored at NMPC_QP_WARM_FLOOR,
 * so the start is strictly interior whatever those fields hold (a NaN fails the comparison and takes
 * the floor too). The same start as the condensed method's (nmpc_qp_condensed.c). */
static nmpc_real at_least(nmpc_real x, nmpc_real floor)
{
    return x > floor ? x : floor;
}

static void ipm_start(nmpc_qp *qp)
{
    int i, j, a;
    const nmpc_real floor = NMPC_QP_WARM_FLOOR;
    if (qp->hessian_factor)
        expand_hessian(qp);
    /* P_N = Q_N does not depend on the iterate: its factor once per solve */
    for (a = 0; a < NMPC_NZ; ++a)
        for (j = a; j < NMPC_NZ; ++j)
            qp->riccati.Rm[NMPC_N][NMPC_NU + a][NMPC_NU + j] = qp->Q[NMPC_N][a][j];
    qp->riccati.qn_ok = cholesky_upper(qp->riccati.Rm[NMPC_N], NMPC_NU, NMPC_QP_NM);
    for (a = 0; a < NMPC_NZ; ++a)
        for (j = 0; j < NMPC_NZ; ++j)
            qp->riccati.P[NMPC_N][a][j] = j >= a ? qp->Q[NMPC_N][a][j] : qp->Q[NMPC_N][j][a];
    qp->riccati.du_struct = has_du_structure(qp);
    for (i = 0; i < NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a) {
            for (j = 0; j < NMPC_NU; ++j)
                qp->riccati.BAt[i][j][a] = qp->B[i][a][j];
            for (j = 0; j < NMPC_NZ; ++j)
                qp->riccati.BAt[i][NMPC_NU + j][a] = qp->A[i][a][j];
        }
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            for (a = 0; a < NMPC_NZ; ++a)
                qp->riccati.CDt[i][a][j] = qp->C[i][j][a];
            for (a = 0; a < NMPC_NU; ++a)
                qp->riccati.CDt[i][NMPC_NZ + a][j] = qp->D[i][j][a];
        }
    for (i = 0; i <= NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a)
            qp->dz[i][a] = i == 0 ? qp->dz0[a] : (nmpc_real)0;
    for (i = 0; i < NMPC_N; ++i) {
        for (a = 0; a < NMPC_NU; ++a)
            qp->du[i][a] = 0;
        for (a = 0; a < NMPC_NZ; ++a)
            qp->pi[i][a] = 0;
        for (j = 0; j < NMPC_NG; ++j) {
            const nmpc_real v = row(qp, i, j, qp->dz[i], qp->du[i]);
            const int soft = qp->soft[i][j];
            /* the warm start's values, read before the fields are reset */
            const nmpc_real wl = at_least(qp->lam_lg[i][j], floor), wu = at_least(qp->lam_ug[i][j], floor);
            const nmpc_real wsl = at_least(qp->sl[i][j], floor), wsu = at_least(qp->su[i][j], floor);
            qp->riccati.t_lg[i][j] = qp->lam_lg[i][j] = qp->riccati.t_ug[i][j] = qp->lam_ug[i][j] = 0;
            qp->sl[i][j] = qp->su[i][j] = qp->riccati.lam_sl[i][j] = qp->riccati.lam_su[i][j] = 0;
            qp->riccati.dt_lg[i][j] = qp->riccati.dlam_lg[i][j] = qp->riccati.dt_ug[i][j] = qp->riccati.dlam_ug[i][j] = 0;
            qp->riccati.dsl[i][j] = qp->riccati.dsu[i][j] = qp->riccati.dlam_sl[i][j] = qp->riccati.dlam_su[i][j] = 0;
            if (qp->has_lg[i][j]) {
                const nmpc_real margin = v - qp->lg[i][j];
                if (!qp->warm_start) {
                    qp->riccati.t_lg[i][j] = at_least(margin + (soft ? 1 : 0), 1);
                    qp->lam_lg[i][j] = 1;
                    if (soft)
                        qp->sl[i][j] = qp->riccati.lam_sl[i][j] = 1;
                } else {
                    qp->lam_lg[i][j] = wl;
                    if (soft) {
                        qp->sl[i][j] = wsl;
                        qp->riccati.lam_sl[i][j] = at_least(qp->Zl[i][j] * wsl + qp->zl[i][j] - wl, floor);
                    }
                    qp->riccati.t_lg[i][j] = at_least(margin + qp->sl[i][j], floor);
                }
            }
            if (qp->has_ug[i][j]) {
                const nmpc_real margin = qp->ug[i][j] - v;
                if (!qp->warm_start) {
                    qp->riccati.t_ug[i][j] = at_least(margin + (soft ? 1 : 0), 1);
                    qp->lam_ug[i][j] = 1;
                    if (soft)
                        qp->su[i][j] = qp->riccati.lam_su[i][j] = 1;
                } else {
                    qp->lam_ug[i][j] = wu;
                    if (soft) {
                        qp->su[i][j] = wsu;
                        qp->riccati.lam_su[i][j] = at_least(qp->Zu[i][j] * wsu + qp->zu[i][j] - wu, floor);
                    }
                    qp->riccati.t_ug[i][j] = at_least(margin + qp->su[i][j], floor);
                }
            }
        }
    }
}

/* On a failed solve the primal solution is set to zero wherever it is not finite, so no NaN leaves. */
static void sanitize(nmpc_qp *qp)
{
    int i, a;
    for (i = 0; i <= NMPC_N; ++i)
        for (a = 0; a < NMPC_NZ; ++a)
            if (!(qp->dz[i][a] - qp->dz[i][a] == 0))
                qp->dz[i][a] = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (a = 0; a < NMPC_NU; ++a)
            if (!(qp->du[i][a] - qp->du[i][a] == 0))
                qp->du[i][a] = 0;
}

/* largest multiplier: grows without bound on an infeasible problem */
static nmpc_real ipm_lam_max(const nmpc_qp *qp)
{
    int i, j;
    nmpc_real m = 0;
    for (i = 0; i < NMPC_N; ++i)
        for (j = 0; j < NMPC_NG; ++j) {
            if (qp->lam_lg[i][j] > m)
                m = qp->lam_lg[i][j];
            if (qp->lam_ug[i][j] > m)
                m = qp->lam_ug[i][j];
        }
    return m;
}

/* ---- the interior-point core's operations (nmpc_ipm_core.c) ---- */

static nmpc_real ipm_direction(nmpc_qp *qp)
{
    eliminate(qp);
    lq_solve(qp);
    return recover(qp);
}

static void ipm_finish(nmpc_qp *qp, int failed)
{
    if (failed)
        sanitize(qp);
}

static int ipm_iterate_arrays(nmpc_qp *qp, nmpc_real *x[], nmpc_real *best[], int n[])
{
    nmpc_qp_riccati_ws *w = &qp->riccati;
    nmpc_real *rows[8];
    int v;
    rows[0] = &w->t_lg[0][0];
    rows[1] = &qp->lam_lg[0][0];
    rows[2] = &w->t_ug[0][0];
    rows[3] = &qp->lam_ug[0][0];
    rows[4] = &qp->sl[0][0];
    rows[5] = &w->lam_sl[0][0];
    rows[6] = &qp->su[0][0];
    rows[7] = &w->lam_su[0][0];
    x[0] = &qp->dz[0][0];
    best[0] = &w->best_dz[0][0];
    n[0] = (NMPC_N + 1) * NMPC_NZ;
    x[1] = &qp->du[0][0];
    best[1] = &w->best_du[0][0];
    n[1] = NMPC_N * NMPC_NU;
    x[2] = &qp->pi[0][0];
    best[2] = &w->best_pi[0][0];
    n[2] = NMPC_N * NMPC_NZ;
    for (v = 0; v < 8; ++v) {
        x[3 + v] = rows[v];
        best[3 + v] = &w->best_rows[v][0][0];
        n[3 + v] = NMPC_N * NMPC_NG;
    }
    return 11;
}

#include "nmpc_ipm_core.c"

int nmpc_qp_solve(nmpc_qp *qp)
{
    return ipm_solve(qp);
}

/* Nothing depends on the matrices alone here: the Riccati recursion runs on the barrier weights of
 * each iteration. The pair exists so that callers are the same for every method. */
void nmpc_qp_prepare(nmpc_qp *qp)
{
    (void)qp;
}

int nmpc_qp_solve_prepared(nmpc_qp *qp)
{
    return ipm_solve(qp);
}
