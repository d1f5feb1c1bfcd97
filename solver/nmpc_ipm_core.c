/* nmpc_ipm_core.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The primal-dual interior-point iteration (Mehrotra predictor-corrector) that the Riccati and the
 * condensed method share: the stopping rules, mu's target and the centring, Mehrotra's safeguard, the
 * stall test, the best iterate and the infeasibility test, each once.
 *
 * The including method file defines, before it includes this file (qp: the QP; m: the number of
 * complementarity pairs):
 *   void ipm_start(qp)                 the start point (and the data the iteration needs)
 *   nmpc_real ipm_residuals(qp, &m)    res_dual, res_primal, res_dynamics and mu of the iterate; returns mu
 *   int ipm_factorize(qp)              the barrier weights and the factorisation of the Newton matrix
 *                                      (shared by predictor and corrector); 0 if it failed
 *   void ipm_set_rc(qp, sigma_mu, c)   complementarity targets t lam - sigma mu (+ dt dlam if c)
 *   nmpc_real ipm_direction(qp)        the Newton direction for the current targets with the current
 *                                      factorisation; returns the step to the boundary in (0, 1]
 *   nmpc_real ipm_mu_after(qp, a, m)   mu after a step a along the direction
 *   void ipm_take_step(qp, a)
 *   nmpc_real ipm_lam_max(qp)          the largest multiplier
 *   int ipm_iterate_arrays(qp, x, b, n) the arrays that make up an iterate (x[v], n[v] entries) and their
 *                                      copies in the best iterate (b[v]); returns their number
 *   void ipm_finish(qp, failed)        the solution fields from the iterate; failed: no NaN may leave
 * and the QP's member best (nmpc_qp_best_iterate). Part of nmpc_qp.c.
 */

#define IPM_MAX_ARRAYS 11

/* An unconverged solve (at the iteration limit, or stalled) returns the best iterate it passed within
 * the band the SQP accepts (NMPC_QP_NEARLY_CONVERGED x the tolerances), by its worst residual over its
 * tolerance (mu over its target): in float, at mu's target, Newton's steps can make the dual residual
 * grow again. */
static nmpc_real ipm_score(const nmpc_qp *qp, nmpc_real mu_tol)
{
    nmpc_real e = qp->res_dual > qp->res_primal ? qp->res_dual : qp->res_primal, x;
    e = (qp->res_dynamics > e ? qp->res_dynamics : e) / qp->tolerance;
    x = qp->mu / mu_tol;
    return x > e ? x : e;
}

/* copies the iterate into the best iterate (save = 1) or back (save = 0) */
static void ipm_transfer_best(nmpc_qp *qp, int save)
{
    nmpc_real *x[IPM_MAX_ARRAYS], *b[IPM_MAX_ARRAYS];
    nmpc_real *res[4];
    int n[IPM_MAX_ARRAYS], v, k;
    const int arrays = ipm_iterate_arrays(qp, x, b, n);
    res[0] = &qp->res_dual;
    res[1] = &qp->res_primal;
    res[2] = &qp->res_dynamics;
    res[3] = &qp->mu;
    for (v = 0; v < arrays; ++v)
        for (k = 0; k < n[v]; ++k) {
            if (save)
                b[v][k] = x[v][k];
            else
                x[v][k] = b[v][k];
        }
    for (v = 0; v < 4; ++v) {
        if (save)
            qp->best.res[v] = *res[v];
        else
            *res[v] = qp->best.res[v];
    }
}

static void ipm_keep_best(nmpc_qp *qp, nmpc_real mu_tol)
{
    const nmpc_real e = ipm_score(qp, mu_tol);
    if (!(e <= NMPC_QP_NEARLY_CONVERGED) || (qp->best.score >= 0 && !(e < qp->best.score)))
        return;
    ipm_transfer_best(qp, 1);
    qp->best.score = e;
}

/* back to the best iterate if the current one is worse (or not finite) */
static void ipm_restore_best(nmpc_qp *qp, nmpc_real mu_tol)
{
    if (qp->best.score >= 0 && !(ipm_score(qp, mu_tol) <= qp->best.score))
        ipm_transfer_best(qp, 0);
}

static int ipm_converged(const nmpc_qp *qp, nmpc_real mu_tol)
{
    return qp->res_dual <= qp->tolerance && qp->res_primal <= qp->tolerance && qp->res_dynamics <= qp->tolerance &&
           qp->mu <= mu_tol;
}

static int ipm_solve(nmpc_qp *qp)
{
    const nmpc_real mu_tol = NMPC_QP_MU_TOLERANCE(qp);
    nmpc_real rd_least = 0;
    int it, m = 0, stalled = -1; /* -1: not polishing */
    ipm_start(qp);
    qp->best.score = -1;
    for (it = 0; it < qp->max_iterations; ++it) {
        const nmpc_real mu = ipm_residuals(qp, &m);
        nmpc_real alpha, mu_aff, sigma, sigma_mu;
        qp->iterations = it;
        if (!(qp->res_dual == qp->res_dual) || !(qp->res_primal == qp->res_primal) ||
            !(qp->res_dynamics == qp->res_dynamics) || !(mu == mu)) {
            ipm_finish(qp, 1);
            return NMPC_QP_NAN;
        }
        if (ipm_converged(qp, mu_tol)) {
            ipm_finish(qp, 0);
            return NMPC_QP_SUCCESS;
        }
        ipm_keep_best(qp, mu_tol);
        /* mu at its target and the primal residuals met: only the dual residual is left. Iterations
         * that do not bring it below half its value when the count last restarted are counted; after
         * NMPC_QP_POLISH_ITERATIONS of them, once some iterate (this one or an earlier) has been in the
         * band the SQP accepts, the precision cannot resolve it */
        if (mu <= mu_tol && qp->res_primal <= qp->tolerance && qp->res_dynamics <= qp->tolerance) {
            if (stalled < 0 || qp->res_dual < rd_least / 2) {
                rd_least = qp->res_dual;
                stalled = 0;
            } else if (qp->best.score >= 0 && ++stalled >= NMPC_QP_POLISH_ITERATIONS) {
                ipm_restore_best(qp, mu_tol);
                ipm_finish(qp, 1);
                return NMPC_QP_STALLED;
            }
        } else {
            stalled = -1;
        }
        /* predictor (affine scaling): sigma = 0; the factorisation is kept for the corrector */
        ipm_set_rc(qp, 0, 0);
        if (!ipm_factorize(qp)) {
            ipm_finish(qp, 1);
            return NMPC_QP_FACTORIZATION;
        }
        alpha = ipm_direction(qp);
        if (m > 0) {
            /* corrector with Mehrotra's centring sigma = (mu_aff / mu)^3, same factorisation, never
             * aiming below NMPC_QP_MU_AIM of mu's target */
            mu_aff = ipm_mu_after(qp, alpha, m);
            sigma = mu > 0 ? (mu_aff / mu) * (mu_aff / mu) * (mu_aff / mu) : 0;
            if (sigma > 1)
                sigma = 1;
            sigma_mu = sigma * mu > NMPC_QP_MU_AIM * mu_tol ? sigma * mu : NMPC_QP_MU_AIM * mu_tol;
            ipm_set_rc(qp, sigma_mu, 1);
            alpha = ipm_direction(qp);
            /* Mehrotra's safeguard: a predictor blocked after a few percent of its step has products
             * dt dlam that mislead the corrector, and its step can raise mu; the iterates then cycle
             * with mu unchanged. The plain centred Newton step towards sigma mu replaces such a
             * corrector (same factorisation). Below the aim's floor (sigma mu > mu) the corrector is
             * meant to raise mu. */
            if (sigma_mu < mu && ipm_mu_after(qp, alpha, m) > mu) {
                ipm_set_rc(qp, sigma_mu, 0);
                alpha = ipm_direction(qp);
            }
        }
        ipm_take_step(qp, alpha);
        /* multipliers beyond 1e10 (normalised units) with the primal residual still open: the rows
         * cannot be met; stop before anything overflows */
        if (ipm_lam_max(qp) > 1e10 && qp->res_primal > qp->tolerance) {
            ipm_finish(qp, 1);
            qp->iterations = it + 1;
            return NMPC_QP_INFEASIBLE;
        }
    }
    ipm_residuals(qp, &m);
    qp->iterations = qp->max_iterations;
    ipm_keep_best(qp, mu_tol);
    ipm_restore_best(qp, mu_tol);
    if (ipm_converged(qp, mu_tol)) {
        ipm_finish(qp, 0);
        return NMPC_QP_SUCCESS;
    }
    /* not converged: an infeasible problem shows as primal residuals that stay while multipliers grow */
    ipm_finish(qp, 1);
    if (qp->res_primal > qp->tolerance && ipm_lam_max(qp) > 1e6)
        return NMPC_QP_INFEASIBLE;
    return NMPC_QP_MAXITER;
}
