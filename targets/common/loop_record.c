/* loop_record.c - records the HCCI closed loop of the x86-64 build for the embedded targets (replay.h).
 *   loop_record CYCLES DATA.c
 * The plant is the network model itself; the measurement noise (1 % of each output's range, a fixed LCG)
 * and the IMEP reference (2.5 / 4.5 bar, alternating every 50 cycles) are those of
 * tests/bench/loop_driver.c. Writes DATA.c with, per cycle, the applied input, the measurement and the
 * reference the controller received, as exact hexadecimal literals, and prints the controller's lines
 * in the format of replay_run (so that the x86-64 replay can be checked against the loop itself). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hcci_solver.h"

static hcci_solver solver;

static void put_real(FILE *f, hcci_real x)
{
    fprintf(f, sizeof x == sizeof(float) ? "%af" : "%a", (double)x);
}

static void put_row(FILE *f, const hcci_real *v, int n)
{
    int i;
    fputs("{", f);
    for (i = 0; i < n; ++i) {
        if (i)
            fputs(", ", f);
        put_real(f, v[i]);
    }
    fputs("}", f);
}

int main(int argc, char **argv)
{
    static const double range[4] = {5, 17, 500, 15}; /* the HCCI outputs' ranges (specs/hcci.json) */
    hcci_real (*u_in)[HCCI_NU], (*y_in)[HCCI_NY], (*ref_in)[HCCI_NY];
    hcci_real u[HCCI_NU] = {0.7f, 0.3f, 220}, y[HCCI_NY], ref[HCCI_NY];
    hcci_model m, plant;
    unsigned noise = 1;
    char *end = NULL;
    long cycles;
    int k, i;
    FILE *f;
    if (argc != 3) {
        fprintf(stderr, "usage: loop_record CYCLES DATA.c\n");
        return 2;
    }
    cycles = strtol(argv[1], &end, 10);
    if (!end || *end || cycles < 1 || cycles > 100000) {
        fprintf(stderr, "loop_record: CYCLES must be an integer in 1..100000, not \"%s\"\n", argv[1]);
        return 2;
    }
    u_in = malloc(sizeof *u_in * (size_t)cycles);
    y_in = malloc(sizeof *y_in * (size_t)cycles);
    ref_in = malloc(sizeof *ref_in * (size_t)cycles);
    if (!u_in || !y_in || !ref_in) {
        fprintf(stderr, "loop_record: out of memory\n");
        return 1;
    }
    hcci_solver_init(&solver);
    hcci_model_init(&m);
    hcci_model_init(&plant);
    for (k = 0; k < cycles; ++k) {
        hcci_real v[HCCI_NV], xn[HCCI_NX], yy[HCCI_NY];
        int st;
        hcci_model_network_input(u, plant.y_prev, v);
        hcci_model_step(plant.x, v, xn, yy);
        memcpy(plant.x, xn, sizeof xn);
        memcpy(plant.y_prev, yy, sizeof yy);
        for (i = 0; i < HCCI_NY; ++i) {
            noise = noise * 1664525u + 1013904223u;
            y[i] = (hcci_real)((double)yy[i] + 0.01 * range[i % 4] * ((double)(noise >> 8) / 16777216.0 - 0.5) * 3.46);
        }
        memcpy(u_in[k], u, sizeof u);
        memcpy(y_in[k], y, sizeof y);
        hcci_model_observe(&m, u, y, NULL);
        hcci_solver_set_initial_state(&solver, m.x, m.y_prev, u);
        for (i = 0; i < HCCI_NY; ++i)
            ref[i] = solver.y_ref[0][i];
        ref[0] = (hcci_real)((k / 50) % 2 ? 4.5 : 2.5);
        memcpy(ref_in[k], ref, sizeof ref);
        hcci_solver_set_reference_all(&solver, ref);
        st = hcci_solver_solve(&solver);
        hcci_solver_get_control(&solver, u);
        printf("cycle %d status %d u", k, st);
        for (i = 0; i < HCCI_NU; ++i) {
            unsigned long long b = 0;
            if (sizeof u[i] == 4) {
                unsigned int w;
                memcpy(&w, &u[i], 4);
                b = w;
            } else {
                memcpy(&b, &u[i], 8);
            }
            printf(" %0*llx", (int)(2 * sizeof u[i]), b);
        }
        printf("\n");
    }
    f = fopen(argv[2], "w");
    if (!f) {
        fprintf(stderr, "loop_record: cannot write %s\n", argv[2]);
        return 1;
    }
    fprintf(f, "/* written by targets/common/loop_record.c: %ld cycles of the x86-64 %s build's HCCI loop */\n"
               "#include \"replay.h\"\n\nconst int replay_cycles = %ld;\n",
            cycles, sizeof(hcci_real) == sizeof(float) ? "float" : "double", cycles);
    for (i = 0; i < 3; ++i) {
        static const char *name[3] = {"replay_u_in", "replay_y", "replay_ref"};
        const int n = i == 0 ? HCCI_NU : HCCI_NY;
        fprintf(f, "const hcci_real %s[][%s] = {\n", name[i], i == 0 ? "HCCI_NU" : "HCCI_NY");
        for (k = 0; k < cycles; ++k) {
            fputs("    ", f);
            put_row(f, i == 0 ? u_in[k] : i == 1 ? y_in[k] : ref_in[k], n);
            fputs(k + 1 < cycles ? ",\n" : "\n", f);
        }
        fputs("};\n", f);
    }
    free(u_in);
    free(y_in);
    free(ref_in);
    return fclose(f) == 0 ? 0 : 1;
}
