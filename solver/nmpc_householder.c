/* nmpc_householder.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * L L' + X'X for the nh rows of X: the update of a lower Cholesky factor L by rows of very large weight
 * (sqrt(d) times a constraint row), which added to the matrix would swamp it in rounding. A QR
 * factorisation of [L'; X] with one Householder reflection per column: one square root and one division
 * per column for all rows together. Column k: v = [L_kk + n; X(:,k)], n = |[L_kk; X(:,k)]|, maps [L_kk;
 * X(:,k)] to [-n; 0]; the reflected column of L is negated to keep the diagonal positive. Only columns <
 * ncols are updated (the rest of L is not needed then); X is overwritten. The includer defines
 * NMPC_HH_DIM, the row length of L and X.
 */
static void householder_update(nmpc_real L[][NMPC_HH_DIM], nmpc_real X[][NMPC_HH_DIM], int nh, int ncols)
{
    int k, a, h;
    for (k = 0; k < ncols && nh > 0; ++k) {
        nmpc_real sigma = 0, lk = L[k][k], n, v0, tau;
        for (h = 0; h < nh; ++h)
            sigma += X[h][k] * X[h][k];
        if (sigma == 0)
            continue; /* nothing below the diagonal in this column */
        n = NMPC_SQRT(lk * lk + sigma);
        v0 = lk + n;
        tau = 2 / (v0 * v0 + sigma);
        for (a = k + 1; a < NMPC_HH_DIM; ++a) {
            nmpc_real w = v0 * L[a][k], f;
            for (h = 0; h < nh; ++h)
                w += X[h][a] * X[h][k];
            f = tau * w;
            L[a][k] = f * v0 - L[a][k]; /* reflected and negated */
            for (h = 0; h < nh; ++h)
                X[h][a] -= f * X[h][k];
        }
        L[k][k] = n;
    }
}
