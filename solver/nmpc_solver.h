/* nmpc_solver.h - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * Nonlinear MPC for one network: a Gauss-Newton SQP (or real-time iteration) over the Delta-u-augmented
 * model, with the QP method of NMPC_QP_METHOD (docs/formulation.md: the problem, the algorithms, the warm
 * start). All memory lives in one caller-owned nmpc_solver (its size: sizeof(nmpc_solver)). No heap, no
 * static mutable data.
 *
 * Typical cycle (full SQP):
 *   nmpc_solver_init(&s);                                              (once)
 *   nmpc_model_observe(&model, u_applied, y_measured, y_predicted);    (the observer, each cycle)
 *   nmpc_solver_set_initial_state(&s, model.x, y_measured, u_applied);
 *   nmpc_solver_set_reference_all(&s, y_ref);
 *   status = nmpc_solver_solve(&s);
 *   nmpc_solver_get_control(&s, u_next);                               (always safe to apply)
 * RTI: nmpc_solver_prepare() before the measurement, nmpc_solver_feedback() after
 * nmpc_solver_set_initial_state().
 *
 * Body of a generated <name>_solver.h, which includes it between nmpc_names.h and nmpc_names_end.h so that
 * every name carries the spec's prefix; no include guard of its own.
 */
#include "nmpc_workspace.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Status of a solve. The values are fixed: the UDP protocol carries them (docs/protocol.md). */
typedef enum {
    NMPC_SUCCESS = 0,      /* converged to the tolerances (or no resolvable merit decrease left) */
    NMPC_NAN_DETECTED = 1, /* non-finite number; fallback plan returned */
    NMPC_MAXITER = 2,      /* iteration limit or deadline before the tolerances; valid plan */
    NMPC_MINSTEP = 3,      /* no merit decrease found in the last iteration allowed; last accepted plan */
    NMPC_QP_FAILURE = 4,   /* QP did not converge; fallback plan returned */
    NMPC_READY = 5,        /* RTI preparation done */
    NMPC_INFEASIBLE = 7    /* hard constraints cannot be met; fallback plan returned */
} nmpc_status;

/* Why a solve stopped (stats.stop_reason); docs/formulation.md, "Convergence and statistics" */
typedef enum {
    NMPC_STOP_CONVERGED = 0,   /* tolerances met, or no merit decrease resolvable at the precision */
    NMPC_STOP_ITERATIONS = 1,  /* max_sqp_iterations QPs solved */
    NMPC_STOP_DEADLINE = 2,    /* opt.deadline_us would have been passed by one more iteration */
    NMPC_STOP_NO_DECREASE = 3, /* the last iteration allowed found no merit decrease (MINSTEP) */
    NMPC_STOP_FAILURE = 4      /* QP failure, NaN or infeasibility: the fallback plan */
} nmpc_stop_reason;

/* A caller's clock for the time-bounded mode: microseconds from any fixed origin, non-decreasing. */
typedef long (*nmpc_clock_us)(void *context);

/* Solver options; nmpc_solver_init sets the spec's values, the caller may change them at run time. */
typedef struct {
    int rti;                 /* 0: full SQP per solve, 1: real-time iteration (prepare/feedback) */
    int max_sqp_iterations;
    nmpc_real tol_stationarity, tol_constraint;
    int line_search;         /* 1: merit backtracking with forward simulation (RTI: its acceptance
                              * test), 0: full steps */
    int max_line_search_steps;
    nmpc_real regularization; /* added to the Gauss-Newton Hessian's diagonal */
    int qp_max_iterations;
    nmpc_real qp_tolerance;                 /* the QP's residuals */
    nmpc_real qp_complementarity_tolerance; /* the interior point's mu stops at min(qp_tolerance, this) */
    int qp_warm_start; /* 1: a QP starts from the previous QP's multipliers: SQP iterations after the
                        * first, and with an interior point also a solve's first QP and RTI's feedback
                        * QP when the previous QP was solved (docs/formulation.md, "Warm start and shift") */
    int warm_start;    /* 1: start from the shifted previous plan, 0: hold the last input */
    /* RTI: the feedback moves each planned input u_i by at most this fraction of the input's range
     * (upper - lower) from the plan prepare() linearised at; 0: no limit. The trust region of RTI's one
     * Gauss-Newton step: on a strongly nonlinear network a large step leaves the region where the
     * linearisation holds; with line_search the feedback's acceptance test then shortens or rejects
     * the step (docs/formulation.md, "Warm start and shift") */
    nmpc_real rti_input_step_limit;
    /* RTI: SQP iterations prepare() runs from the state the plan predicts for the next measurement
     * before it linearises there (advanced step); 0: it linearises at the shifted plan (classic RTI).
     * Each costs about one SQP iteration in prepare(), none in feedback() (docs/formulation.md,
     * "Advanced-step preparation") */
    int rti_preparation_iterations;
    int jacobian_cache; /* 1: model Jacobians through the cache (the same numbers, fewer operations when
                         * a block's ReLU pattern repeats), 0: step_jac every time */
    /* Time-bounded mode (docs/formulation.md, "Time-bounded mode"): > 0: solve() starts no further SQP
     * iteration when, by the clock, the time since its start plus its longest iteration so far would
     * exceed deadline_us microseconds (the first iteration always runs; max_sqp_iterations still caps),
     * and returns the best plan so far with stats.stop_reason NMPC_STOP_DEADLINE. The clock: clock_us
     * (called with clock_context) if set, else the build's NMPC_CLOCK_SECONDS / NMPC_POSIX_CLOCK if any;
     * with neither, deadline_us is ignored. 0: no deadline. */
    long deadline_us;
    nmpc_clock_us clock_us;
    void *clock_context;
} nmpc_options;

/* Statistics of the last solve (or feedback). Times are 0 unless a clock is configured (the generated
 * README, "Timers"). */
typedef struct {
    int status;            /* nmpc_status */
    int sqp_iterations;
    int qp_iterations;     /* summed over the SQP iterations */
    int qp_iterations_max; /* largest of one QP */
    int line_search_steps; /* step halvings, summed (RTI: trials its acceptance test rejected) */
    int stop_reason;       /* nmpc_stop_reason */
    int qp_retries;        /* QPs solved again after a failure (cold start, more regularisation) */
    int damped_qps;        /* QPs solved with Levenberg-Marquardt damping after a line search failed */
    int qp_status;         /* nmpc_qp_status of the last QP */
    nmpc_real kkt_stationarity; /* ||H d||_inf of the last QP = NLP stationarity at its iterate */
    nmpc_real kkt_constraint;   /* largest hard-row violation (normalised) + largest defect */
    nmpc_real defect;           /* largest |F(z_i, du_i) - z_{i+1}| of the last iterate (0 with line search) */
    nmpc_real cost;             /* merit function of the returned plan (RTI without line_search: of its
                                 * linearised prediction) */
    /* seconds; the line search's full-step trial also evaluates the Jacobians of the next QP (except in
     * the last iteration): that model time counts in time_line_search, not in time_linearize */
    double time_total, time_linearize, time_qp, time_line_search, time_feedback;
} nmpc_stats;

typedef struct {
    /* ---- problem data (physical units); set by init from the spec, changeable at run time ---- */
    nmpc_real y_ref[NMPC_N + 1][NMPC_NY];
    nmpc_real u_ref[NMPC_NU];
    nmpc_real w_y[NMPC_NY], w_u[NMPC_NU], w_du[NMPC_NU]; /* weights on normalised errors */
    nmpc_real terminal_weight;
    nmpc_real g_lower[NMPC_NG], g_upper[NMPC_NG]; /* row bounds, physical (rows: <NAME>_ROW_*) */
    nmpc_real zl[NMPC_NG], zu[NMPC_NG], Zl[NMPC_NG], Zu[NMPC_NG]; /* soft rows' penalties */
    /* Offset-free tracking (spec mpc.disturbance; docs/formulation.md, "Offset-free tracking"): y_dist is
     * the output-disturbance estimate, physical units, added to every predicted output (cost and output
     * rows; the fed-back network inputs stay the model's). set_initial_state updates it from the
     * measured outputs it is given: y_dist += dist_gain (y_meas - (y_model + y_dist)), where y_model is
     * the model's prediction of that measurement from the previous z_0 and the applied inputs. A gain of
     * 0 leaves that output's estimate alone; set y_dist to 0 to restart the estimate. */
    nmpc_real dist_gain[NMPC_NY];
    nmpc_real y_dist[NMPC_NY];
    nmpc_options opt;
    /* ---- statistics of the last solve: nmpc_solver_get_stats ---- */
    nmpc_stats stats;
    /* ---- everything else (nmpc_workspace.h) ---- */
    nmpc_workspace work;
} nmpc_solver;

/* Defaults from the spec; plan = hold (set by the first set_initial_state). Returns 0. */
int nmpc_solver_init(nmpc_solver *s);

/* z_0 of this cycle: the observer's LSTM state x, the last cycle's measured outputs (the fed-back ones
 * enter z_0; all of them update y_dist where dist_gain > 0) and the inputs applied in the last cycle. */
void nmpc_solver_set_initial_state(nmpc_solver *s, const nmpc_real x[NMPC_NX], const nmpc_real y_prev[NMPC_NY],
                                   const nmpc_real u_prev[NMPC_NU]);

/* References in physical units: one stage (0..N, N = terminal) or all stages. */
void nmpc_solver_set_reference(nmpc_solver *s, int stage, const nmpc_real y_ref[NMPC_NY]);
void nmpc_solver_set_reference_all(nmpc_solver *s, const nmpc_real y_ref[NMPC_NY]);
void nmpc_solver_set_input_reference(nmpc_solver *s, const nmpc_real u_ref[NMPC_NU]);

/* Weights (on normalised errors, as in the spec) and bounds at run time. Bounds of a row that has no such
 * side in the spec are ignored; returns -1 for a bad index or lower > upper, else 0. */
int nmpc_solver_set_output_weight(nmpc_solver *s, int output, nmpc_real w);
int nmpc_solver_set_input_weight(nmpc_solver *s, int input, nmpc_real w, nmpc_real w_rate);
int nmpc_solver_set_row_bounds(nmpc_solver *s, int row, nmpc_real lower, nmpc_real upper);

/* Full SQP from the (shifted) previous plan. Returns a nmpc_status; the plan is always safe to apply. */
int nmpc_solver_solve(nmpc_solver *s);

/* Real-time iteration: prepare() before the measurement (shift, linearise at the predicted z_0),
 * feedback() after set_initial_state (one QP with the measured z_0, full step). */
int nmpc_solver_prepare(nmpc_solver *s);
int nmpc_solver_feedback(nmpc_solver *s);

/* Results */
void nmpc_solver_get_control(const nmpc_solver *s, nmpc_real u0[NMPC_NU]);
/* Predicted trajectories, a forward simulation of the returned plan from z_0: u[i], y[i] for stages
 * 0..N-1 and x[i] (LSTM state) for 0..N. Any pointer may be NULL. After an RTI feedback, which leaves the
 * simulation out of its latency, y and x cost N model evaluations here (u alone costs none). */
void nmpc_solver_get_plan(const nmpc_solver *s, nmpc_real u[][NMPC_NU], nmpc_real y[][NMPC_NY],
                          nmpc_real x[][NMPC_NX]);
const nmpc_stats *nmpc_solver_get_stats(const nmpc_solver *s);

/* the name of a nmpc_status ("SUCCESS", "MINSTEP", ...); "UNKNOWN" for any other value */
const char *nmpc_status_string(int status);

#ifdef __cplusplus
}
#endif
