/* nmpc_qp_internal.h - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The rules the QP methods and the SQP share, for the algorithm sources only (not part of the public
 * headers). Needs the instantiation's names (nmpc_names.h).
 */
#ifndef NMPC_QP_INTERNAL_H
#define NMPC_QP_INTERNAL_H

#include <math.h>

/* the interior points' target for mu: min(tolerance, complementarity_tolerance); tolerance where the
 * latter is 0 (a zeroed struct) */
#define NMPC_QP_MU_TOLERANCE(qp)                                                                    \
    ((qp)->complementarity_tolerance > 0 && (qp)->complementarity_tolerance < (qp)->tolerance     \
         ? (qp)->complementarity_tolerance                                                          \
         : (qp)->tolerance)

/* The interior points' corrector never aims mu below this fraction of its target: driving t lam
 * further to 0 only makes the barrier weights lam/t explode and the dual residual stall at the
 * rounding level. float aims at half, double at a tenth, which holds its solutions within nmpcgen
 * verify's 1e-5 of the reference (docs/performance.md, "Design choices"). */
#if NMPC_REAL_IS_FLOAT
#define NMPC_QP_MU_AIM ((nmpc_real)1 / 2)
#else
#define NMPC_QP_MU_AIM ((nmpc_real)1 / 10)
#endif

/* A QP that ends at its iteration limit or stalled counts as solved in the SQP when its residuals are
 * within this factor of the tolerance and mu within it of mu's target (nmpc_sqp.c,
 * qp_nearly_converged) */
#define NMPC_QP_NEARLY_CONVERGED 1000

/* The interior points stop with NMPC_QP_STALLED when, with mu at its target and the primal residuals
 * met, this many iterations have not brought the dual residual below half its value when the count
 * last restarted, while it is above its tolerance, and it or an earlier iterate is within
 * NMPC_QP_NEARLY_CONVERGED of the tolerances (the better of the two is returned). Where the precision
 * resolves it, Newton's steps meet it within a few iterations; in float, at mu's target, the barrier
 * weights lam/t reach 1e9-1e11 and the dual residual can stay above its tolerance for good. */
#define NMPC_QP_POLISH_ITERATIONS 3

#define NMPC_QP_TAU (((nmpc_real)995) / 1000) /* fraction to the boundary */
/* warm start: the least value a slack or multiplier starts from */
#define NMPC_QP_WARM_FLOOR ((nmpc_real)1 / 10)
/* barrier weights above this enter a factor by an orthogonal update instead of its matrix */
#define NMPC_QP_DSPLIT ((nmpc_real)100)

/* Cholesky pivots are floored at this fraction of their diagonal entry: about 100 units of rounding
 * of the precision (1e-14 in double; in float 1e-14 would be below the rounding itself, and a pivot
 * floored there turns the rest of the factor into overflow) */
#if NMPC_REAL_IS_FLOAT
#define NMPC_QP_PIVOT_FLOOR ((nmpc_real)1.2e-5)
#define NMPC_SQRT(x) sqrtf(x)
#define NMPC_FABS(x) fabsf(x)
#else
#define NMPC_QP_PIVOT_FLOOR ((nmpc_real)1e-14)
#define NMPC_SQRT(x) sqrt(x)
#define NMPC_FABS(x) fabs(x)
#endif

#endif /* NMPC_QP_INTERNAL_H */
