/* One solve of the hcci controller built by nmpcgen_add_solver, at the spec's own references. */
#include <stdio.h>

#include "hcci_solver.h"

int main(void)
{
    static hcci_solver solver; /* large: static storage */
    hcci_model model;
    hcci_real y_pred[HCCI_NY], u[HCCI_NU];
    int status, j;

    hcci_solver_init(&solver);
    hcci_model_init(&model);
    hcci_model_observe(&model, solver.u_ref, solver.y_ref[0], y_pred);
    hcci_solver_set_initial_state(&solver, model.x, solver.y_ref[0], solver.u_ref);
    status = hcci_solver_solve(&solver);
    hcci_solver_get_control(&solver, u);
    printf("user_app: %s", hcci_status_string(status));
    for (j = 0; j < HCCI_NU; ++j)
        printf(" %.17g", (double)u[j]);
    printf("\n");
    return status == HCCI_SUCCESS || status == HCCI_MAXITER ? 0 : 1;
}
