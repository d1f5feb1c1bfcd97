/* A deterministic closed loop of a generated "hcci" solver on its own network model, for instruction
 * counts (valgrind --tool=callgrind) and iteration counts that do not depend on the machine's noise,
 * and for reproducing closed-loop behaviour of a spec variant (tests/bench/loop_driver.sh).
 * Plant = the network model; measurement noise 1 % of each output's range (uniform, a fixed LCG seeded
 * with LOOP_DRIVER_SEED, default 1); IMEP reference alternating 2.5 / 4.5 bar every 50 cycles (other levels:
 * LOOP_DRIVER_IMEP="LOW HIGH"), the other references the spec's defaults. LOOP_DRIVER_RTI_STEP_LIMIT sets
 * opt.rti_input_step_limit (0: none).
 * Usage: loop_driver CYCLES [RTI [QP_TOLERANCE [QP_WARM_START]]]; prints one line of totals, and with
 * LOOP_DRIVER_TRACE=1 in the environment one line every 25 cycles. The totals include how well the loop
 * holds its reference: the RMS of the plant's IMEP error over the settled cycles (10 to 49 after each
 * reference step; the noise alone leaves 0.005 bar there) and the cycles with the fuel at a bound.
 * LOOP_DRIVER_CONTROLS=FILE writes every cycle's control (17 significant digits) and status to FILE, one
 * line each: the reference of the Octave MEX test (tests/bindings/test_octave_mex.m). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "hcci_solver.h"
int main(int argc, char **argv) {
    int cycles = argc > 1 ? atoi(argv[1]) : 200, rti = argc > 2 ? atoi(argv[2]) : 0;
    hcci_solver *s = malloc(sizeof *s);
    hcci_model m, plant;
    hcci_real u[HCCI_NU] = {0.7f, 0.3f, 220}, y[HCCI_NY], ref[HCCI_NY];
    const int trace = getenv("LOOP_DRIVER_TRACE") != NULL;
    long qpit = 0; int k, i, st = 0, nsucc = 0, itmax = 0, n_settled = 0, fuel_at_bound = 0;
    double imep_se = 0;
    double imep_low = 2.5, imep_high = 4.5;
    unsigned noise = getenv("LOOP_DRIVER_SEED") ? (unsigned)strtoul(getenv("LOOP_DRIVER_SEED"), NULL, 10) : 1u;
    if (getenv("LOOP_DRIVER_IMEP") && sscanf(getenv("LOOP_DRIVER_IMEP"), "%lf %lf", &imep_low, &imep_high) != 2) {
        fprintf(stderr, "loop_driver: LOOP_DRIVER_IMEP must be two numbers, \"LOW HIGH\" (bar)\n");
        return 2;
    }
    FILE *controls = getenv("LOOP_DRIVER_CONTROLS") ? fopen(getenv("LOOP_DRIVER_CONTROLS"), "w") : NULL;
    if (getenv("LOOP_DRIVER_CONTROLS") && !controls) {
        fprintf(stderr, "loop_driver: cannot write LOOP_DRIVER_CONTROLS=%s\n", getenv("LOOP_DRIVER_CONTROLS"));
        return 2;
    }
    hcci_solver_init(s);
    hcci_model_init(&m); hcci_model_init(&plant);
    for (i = 0; i < HCCI_NY; ++i) y[i] = plant.y_prev[i];
    s->opt.rti = rti;
    if (getenv("LOOP_DRIVER_RTI_STEP_LIMIT"))
        s->opt.rti_input_step_limit = (hcci_real)atof(getenv("LOOP_DRIVER_RTI_STEP_LIMIT"));
    if (argc > 3) s->opt.qp_tolerance = atof(argv[3]);
    if (argc > 4) s->opt.qp_warm_start = atoi(argv[4]);
    for (k = 0; k < cycles; ++k) {
        hcci_real v[HCCI_NV], xn[HCCI_NX], yy[HCCI_NY];
        hcci_model_network_input(u, plant.y_prev, v);
        hcci_model_step(plant.x, v, xn, yy);
        for (i = 0; i < HCCI_NX; ++i) plant.x[i] = xn[i];
        for (i = 0; i < HCCI_NY; ++i) plant.y_prev[i] = yy[i];
        if (k % 50 >= 10) { /* the plant's IMEP against the reference (the same in this 50-cycle segment) */
            const double imep_ref = (k / 50) % 2 ? imep_high : imep_low;
            imep_se += ((double)yy[0] - imep_ref) * ((double)yy[0] - imep_ref);
            ++n_settled;
        }
        for (i = 0; i < HCCI_NY; ++i) {
            /* the HCCI outputs' ranges (specs/hcci.json); uniform noise with a standard deviation of 1 % */
            static const double range[4] = {5, 17, 500, 15};
            noise = noise * 1664525u + 1013904223u;
            y[i] = (hcci_real)(yy[i] + 0.01 * range[i % 4] * ((double)(noise >> 8) / 16777216.0 - 0.5) * 3.46);
        }
        hcci_model_observe(&m, u, y, NULL);
        hcci_solver_set_initial_state(s, m.x, m.y_prev, u);
        for (i = 0; i < HCCI_NY; ++i) ref[i] = s->y_ref[0][i];
        ref[0] = (hcci_real)((k / 50) % 2 ? imep_high : imep_low);
        hcci_solver_set_reference_all(s, ref);
        st = rti ? hcci_solver_feedback(s) : hcci_solver_solve(s);
        qpit += s->stats.qp_iterations;
        nsucc += s->stats.status == 0;
        if (s->stats.qp_iterations_max > itmax) itmax = s->stats.qp_iterations_max;
        hcci_solver_get_control(s, u);
        if (controls) {
            for (i = 0; i < HCCI_NU; ++i) fprintf(controls, "%.17g ", (double)u[i]);
            fprintf(controls, "%d\n", st);
        }
        fuel_at_bound += u[0] <= (hcci_real)0.001 || u[0] >= (hcci_real)1.499;
        if (trace && k % 25 == 0)
            printf("cycle %d: y %.3f %.3f status %d qp status %d qp iterations %d u %.3f %.3f %.1f\n", k, (double)y[0], (double)y[1],
                   s->stats.status, s->stats.qp_status, s->stats.qp_iterations, (double)u[0], (double)u[1], (double)u[2]);
        if (rti) hcci_solver_prepare(s);
    }
    printf("last status %d, qp iterations %ld, max per QP %d, SUCCESS %d of %d, u %g %g %g, settled IMEP RMSE %.4f bar, "
           "fuel at a bound in %d cycles\n",
           st, qpit, itmax, nsucc, cycles, (double)u[0], (double)u[1], (double)u[2],
           n_settled ? sqrt(imep_se / n_settled) : 0.0, fuel_at_bound);
    free(s);
    return controls && fclose(controls) != 0 ? 2 : 0;
}
