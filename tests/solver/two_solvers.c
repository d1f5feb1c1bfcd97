/* Two generated solvers in one program and one file: hcci (double, active set, N = 3) and rqrf3 (a
 * random float spec, Riccati, other sizes). Each runs one closed-loop step from its spec's references,
 * as <name>_example.c does; the program fails unless both end in SUCCESS or MAXITER. */
#include <stdio.h>

#include "hcci_solver.h"
#include "rqrf3_solver.h"

static hcci_solver hcci;
static rqrf3_solver rqrf3;

#define ONE_STEP(p, P, s)                                                                        \
    do {                                                                                         \
        p##_model m;                                                                             \
        p##_real u[P##_NU], y[P##_NY], y_pred[P##_NY], u_next[P##_NU];                          \
        int j;                                                                                   \
        p##_solver_init(&s);                                                                     \
        p##_model_init(&m);                                                                      \
        for (j = 0; j < P##_NU; ++j)                                                             \
            u[j] = s.u_ref[j];                                                                   \
        for (j = 0; j < P##_NY; ++j)                                                             \
            y[j] = s.y_ref[0][j];                                                                \
        p##_model_observe(&m, u, y, y_pred);                                                     \
        p##_solver_set_initial_state(&s, m.x, y, u);                                             \
        p##_solver_set_reference_all(&s, y);                                                     \
        status = p##_solver_solve(&s);                                                           \
        p##_solver_get_control(&s, u_next);                                                      \
        printf("%s: %s, %d QP iterations, u0[0] = %.6g, %lu bytes\n", #p, p##_status_string(status), \
               p##_solver_get_stats(&s)->qp_iterations, (double)u_next[0], (unsigned long)sizeof s); \
        ok = ok && (status == P##_SUCCESS || status == P##_MAXITER);                            \
    } while (0)

int main(void)
{
    int status, ok = 1;
    ONE_STEP(hcci, HCCI, hcci);
    ONE_STEP(rqrf3, RQRF3, rqrf3);
    printf("%s\n", ok ? "both solvers ran" : "a solver failed");
    return ok ? 0 : 1;
}
