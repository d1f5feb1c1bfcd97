/* nmpc_qp_common.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * What every QP method uses: the product with a stage's Hessian (nmpc_qp.h) and the pivot rule of their
 * Cholesky factorisations. Part of nmpc_qp.c.
 */

/* The Cholesky pivot of row c of a factor in progress (row[0..c-1]: the factor's entries, row[c]: the
 * matrix's diagonal entry): row[c] less the squares left of it, floored at NMPC_QP_PIVOT_FLOOR relative
 * to row[c]. With barrier weights of 1e12 and more, rounding can leave the pivot of a (mathematically
 * positive definite) matrix at or below zero, and the floor is a regularisation far below the interior
 * point's tolerance. Returns the factor's diagonal entry, or -1 for a non-finite pivot (the only
 * failure). The Riccati method factors by rows and applies the same rule itself (cholesky_upper). */
#if NMPC_QP_METHOD != NMPC_QP_RICCATI
static nmpc_real cholesky_pivot(const nmpc_real *row, int c)
{
    const nmpc_real diag = row[c], floor = NMPC_QP_PIVOT_FLOOR * (1 + (diag < 0 ? -diag : diag));
    nmpc_real piv = diag;
    int e;
    for (e = 0; e < c; ++e)
        piv -= row[e] * row[e];
    if (!(piv - piv == 0))
        return -1;
    if (!(piv > floor))
        piv = floor;
    return NMPC_SQRT(piv);
}
#endif

/* The product with a stage's Hessian in the form the QP holds: from Q, S, R, or with hessian_factor from
 * the factor and its remainder, O(NL (NZ + NU)) instead of O((NZ + NU)^2). */
void nmpc_qp_hessian_times(const nmpc_qp *qp, int i, const nmpc_real dz[NMPC_NZ],
                               const nmpc_real du[NMPC_NU], nmpc_real hz[NMPC_NZ], nmpc_real hu[NMPC_NU])
{
    const int stage = i < NMPC_N; /* stage N has Q_N only: du and hu are not used */
    int a, c, l;
    if (qp->hessian_factor) {
        nmpc_real t[NMPC_QP_NL];
        for (l = 0; l < NMPC_QP_NL; ++l) {
            nmpc_real s = 0;
            for (c = 0; c < NMPC_NZ; ++c)
                s += qp->Lz[i][l][c] * dz[c];
            for (c = 0; c < NMPC_NU && stage; ++c)
                s += qp->Lu[i][l][c] * du[c];
            t[l] = s;
        }
        for (a = 0; a < NMPC_NZ; ++a) {
            nmpc_real s = qp->Qd[i][a] * dz[a];
            for (l = 0; l < NMPC_QP_NL; ++l)
                s += qp->Lz[i][l][a] * t[l];
            for (c = 0; c < NMPC_NU && stage; ++c)
                s += qp->Sd[i][c][a] * du[c];
            hz[a] = s;
        }
        for (a = 0; a < NMPC_NU && stage; ++a) {
            nmpc_real s = 0;
            for (l = 0; l < NMPC_QP_NL; ++l)
                s += qp->Lu[i][l][a] * t[l];
            for (c = 0; c < NMPC_NZ; ++c)
                s += qp->Sd[i][a][c] * dz[c];
            for (c = 0; c < NMPC_NU; ++c)
                s += qp->Rd[i][a][c] * du[c];
            hu[a] = s;
        }
        return;
    }
    for (a = 0; a < NMPC_NZ; ++a) {
        nmpc_real s = 0;
        for (c = 0; c < NMPC_NZ; ++c)
            s += qp->Q[i][a][c] * dz[c];
        for (c = 0; c < NMPC_NU && stage; ++c)
            s += qp->S[i][c][a] * du[c];
        hz[a] = s;
    }
    for (a = 0; a < NMPC_NU && stage; ++a) {
        nmpc_real s = 0;
        for (c = 0; c < NMPC_NZ; ++c)
            s += qp->S[i][a][c] * dz[c];
        for (c = 0; c < NMPC_NU; ++c)
            s += qp->R[i][a][c] * du[c];
        hu[a] = s;
    }
}
