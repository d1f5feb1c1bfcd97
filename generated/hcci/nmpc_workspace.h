/* nmpc_workspace.h - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The solver's workspace: the plan and its iterate, the linearisation, the QP, the Jacobian cache and the
 * merit bookkeeping (nmpc_sqp.c). Part of the solver struct so that the caller owns all memory; opaque by
 * convention: read results through nmpc_solver_get_control, _get_plan and _get_stats, not from here. Body
 * of a generated <name>_solver.h, included by nmpc_solver.h.
 */

typedef struct {
    /* ---- measured initial state and the plan ---- */
    nmpc_real z0[NMPC_NZ];
    nmpc_real z0_lin[NMPC_NZ];            /* RTI: z_0 the QP was linearised at */
    int has_z0_prev;                      /* z0 holds a previous set_initial_state's (disturbance update) */
    nmpc_real u[NMPC_N][NMPC_NU];         /* plan: absolute inputs of stages 0..N-1 */
    nmpc_real du[NMPC_N][NMPC_NU];        /* current iterate */
    nmpc_real z[NMPC_N + 1][NMPC_NZ];     /* states of the current iterate */
    nmpc_real y[NMPC_N + 1][NMPC_NY];     /* outputs of the current iterate (y_N: terminal) */
    int has_plan;                         /* a previous solve left a plan to shift */
    int plan_simulated;                   /* z, y are the plan's simulation (else RTI's linear
                                           * prediction: get_plan() simulates) */
    int prepared;                         /* RTI: prepare() done */
    int qp_solved;                        /* the last QP was solved: its multipliers are a start */

    /* ---- linearisation and QP ---- */
    nmpc_real res[NMPC_N + 1][NMPC_NR];
    nmpc_real row[NMPC_N][NMPC_NG];       /* normalised row values of the current iterate */
    nmpc_real wr_y[NMPC_NY], wr_u[NMPC_NU], wr_du[NMPC_NU], wr_t[NMPC_NY]; /* sqrt(w)/scale per residual row */
    nmpc_real wl_y[NMPC_NY], wl_t[NMPC_NY]; /* sqrt(2 w)/scale: the output rows of the QP's Hessian factor */
    nmpc_real Yz[NMPC_N + 1][NMPC_NY][NMPC_NZ]; /* dy/dz, dy/ddu of the linearisation (N: terminal) */
    nmpc_real Yu[NMPC_N + 1][NMPC_NY][NMPC_NU]; /* (dz+/dz, dz+/ddu are the QP's A, B) */
    int lin_valid;                        /* A, B, Yz, Yu are those of the current iterate */
    nmpc_real mu_merit;                   /* penalty on hard output rows in the merit */
    nmpc_real merit_cur, merit_mu;        /* merit of the current iterate, at penalty merit_mu */
    nmpc_real qp_model;                   /* g'd + d'Hd/2 of the last QP step d */
    nmpc_real damping;                    /* Levenberg-Marquardt factor of the next QP (0: none) */
    nmpc_qp qp;
    nmpc_jac_cache jac_cache;             /* used when opt.jacobian_cache; emptied by init */
} nmpc_workspace;
