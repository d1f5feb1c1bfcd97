/* kernel_hooks.c - appended by flop_transform.cmake to the benchmark's renamed copies of a generated
 * <name>_qp.c (the counting C++ copy and the timed C copy; never to the generated library itself): entry
 * points to the QP method's static kernels, so that nmpc_bench --kernels can count and time them one by
 * one. The names are prefixed like the copy's own (NMPC_PREFIXED). Each *_bytes function returns the
 * bytes the kernel reads and writes once (its operands' sizes; the arithmetic intensity's denominator).
 */

#if NMPC_QP_METHOD == NMPC_QP_RICCATI
/* an iterate of a solve: k iterations from the cold start (a MAXITER solve leaves the best or the last
 * iterate), then its residuals, the predictor's targets and one factorisation, so that the kernels
 * below can run on it repeatedly (none of them changes the iterate) */
void NMPC_PREFIXED(kern_riccati_setup)(nmpc_qp *qp, int k)
{
    int m = 0;
    const int keep = qp->max_iterations;
    qp->warm_start = 0;
    qp->max_iterations = k;
    (void)ipm_solve(qp);
    qp->max_iterations = keep;
    (void)ipm_residuals(qp, &m);
    ipm_set_rc(qp, 0, 0);
    (void)ipm_factorize(qp);
}

/* the barrier weights and all N stage factorisations */
int NMPC_PREFIXED(kern_riccati_factorize)(nmpc_qp *qp)
{
    return ipm_factorize(qp);
}

/* one direction: elimination of the rows, the LQ solve, the recovery and the step to the boundary */
nmpc_real NMPC_PREFIXED(kern_riccati_direction)(nmpc_qp *qp)
{
    return ipm_direction(qp);
}

/* the LQ solve alone (backward and forward recursion) */
void NMPC_PREFIXED(kern_riccati_lq_solve)(nmpc_qp *qp)
{
    lq_solve(qp);
}

/* the KKT residuals of the iterate */
nmpc_real NMPC_PREFIXED(kern_riccati_residuals)(nmpc_qp *qp)
{
    int m = 0;
    return ipm_residuals(qp, &m);
}

/* per stage i < N: the data A, B, Q, S, R, C, D and the barrier weights read, the next stage's factor
 * read, the stage's factor, 1/diagonal and P written (the stage's local arrays stay in registers and L1
 * and are not counted) */
long NMPC_PREFIXED(kern_riccati_factorize_bytes)(void)
{
    const nmpc_qp *q = 0;
    const long stage = (long)(sizeof q->A[0] + sizeof q->B[0] + sizeof q->Q[0] + sizeof q->S[0] + sizeof q->R[0] +
                              sizeof q->C[0] + sizeof q->D[0] + 2 * sizeof q->riccati.d_lg[0] + 2 * sizeof q->riccati.Rm[0] +
                              sizeof q->riccati.iRd[0] + sizeof q->riccati.P[0]);
    return NMPC_N * stage;
}

/* per stage: the factor, P, A, B, [B A]', C, D read; the gradients, offsets, p, l, the direction and
 * the rows' variables of the elimination and the recovery (about 30 per row) read or written */
long NMPC_PREFIXED(kern_riccati_direction_bytes)(void)
{
    const nmpc_qp *q = 0;
    const long stage = (long)(sizeof q->riccati.Rm[0] + sizeof q->riccati.iRd[0] + sizeof q->riccati.P[0] + sizeof q->A[0] +
                              sizeof q->B[0] + sizeof q->riccati.BAt[0] + sizeof q->C[0] + sizeof q->D[0] +
                              sizeof q->riccati.gz[0] + sizeof q->riccati.gu[0] + sizeof q->riccati.r_dyn[0] +
                              sizeof q->riccati.p[0] + sizeof q->riccati.l[0] + sizeof q->riccati.ddz[0] + sizeof q->riccati.ddu[0] +
                              30 * sizeof q->riccati.d_lg[0]);
    return NMPC_N * stage;
}

long NMPC_PREFIXED(kern_riccati_lq_solve_bytes)(void)
{
    const nmpc_qp *q = 0;
    const long stage = (long)(sizeof q->riccati.Rm[0] + sizeof q->riccati.iRd[0] + sizeof q->riccati.P[0] + sizeof q->A[0] +
                              sizeof q->B[0] + sizeof q->riccati.BAt[0] + sizeof q->riccati.gz[0] + sizeof q->riccati.gu[0] +
                              sizeof q->riccati.r_dyn[0] + sizeof q->riccati.p[0] + sizeof q->riccati.l[0] +
                              sizeof q->riccati.ddz[0] + sizeof q->riccati.ddu[0]);
    return NMPC_N * stage;
}
#endif

#if NMPC_QP_METHOD == NMPC_QP_CONDENSED || NMPC_QP_METHOD == NMPC_QP_ACTIVE_SET
/* the matrices' condensing (Gam, Hc, G) */
void NMPC_PREFIXED(kern_condense)(nmpc_qp *qp)
{
    condense_matrices(qp);
}

/* A, B, the Hessian factor and its remainder, C, D read; Gam, Hc and G written */
long NMPC_PREFIXED(kern_condense_bytes)(void)
{
    const nmpc_qp *q = 0;
    return (long)(sizeof q->A + sizeof q->B + sizeof q->Lz + sizeof q->Lu + sizeof q->Qd + sizeof q->Sd + sizeof q->Rd +
                  sizeof q->C + sizeof q->D + sizeof q->condensing.Gam + sizeof q->condensing.Hc + sizeof q->condensing.G);
}
#endif

#if NMPC_QP_METHOD == NMPC_QP_ACTIVE_SET
/* the Cholesky factor of Hc and its inverse (once per prepare) */
void NMPC_PREFIXED(kern_active_set_factor)(nmpc_qp *qp)
{
    factor_hessian(qp);
}

long NMPC_PREFIXED(kern_active_set_factor_bytes)(void)
{
    const nmpc_qp *q = 0;
    return (long)(sizeof q->condensing.Hc + sizeof q->active_set.Lc + sizeof q->active_set.Linv);
}
#endif
