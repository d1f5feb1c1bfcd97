/* loop_compare.c - compares a target's replay output (replay.h) with the x86-64 reference, control by
 * control.
 *   loop_compare REF.txt TARGET.txt ABS_TOL REL_TOL
 * Every control of every cycle must satisfy |target - ref| <= ABS_TOL + REL_TOL |ref|, and both files
 * must hold the same cycles. Prints the largest deviation (absolute, and as a fraction of the
 * tolerance), the number of bit-identical controls and of cycles whose status differs; the latter are
 * allowed (a status near a tolerance boundary may flip) but shown. Exit 0: within tolerance, 1: not, 2:
 * bad input. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_NU 16

typedef struct {
    int cycle, status, nu;
    double u[MAX_NU];
    unsigned long long bits[MAX_NU];
} row;

/* reads the next "cycle" line; 1: read, 0: end of file, -1: malformed */
static int read_row(FILE *f, const char *name, int lineno_hint, row *r)
{
    char line[1024], *p, *end;
    (void)lineno_hint;
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, "cycle ", 6) != 0)
            continue;
        if (sscanf(line, "cycle %d status %d u", &r->cycle, &r->status) != 2 || !(p = strstr(line, " u "))) {
            fprintf(stderr, "loop_compare: %s: malformed line: %s", name, line);
            return -1;
        }
        p += 3;
        r->nu = 0;
        for (;;) {
            size_t len;
            while (*p == ' ')
                ++p;
            len = strspn(p, "0123456789abcdef");
            if (len == 0)
                break;
            if ((len != 8 && len != 16) || r->nu == MAX_NU) {
                fprintf(stderr, "loop_compare: %s: cycle %d: a control is not 8 or 16 hex digits\n", name, r->cycle);
                return -1;
            }
            r->bits[r->nu] = strtoull(p, &end, 16);
            if (len == 8) {
                unsigned int w = (unsigned int)r->bits[r->nu];
                float x;
                memcpy(&x, &w, sizeof x);
                r->u[r->nu] = x;
            } else {
                memcpy(&r->u[r->nu], &r->bits[r->nu], sizeof(double));
            }
            ++r->nu;
            p = end;
            if (strncmp(p, " instructions", 13) == 0)
                break;
        }
        if (r->nu == 0) {
            fprintf(stderr, "loop_compare: %s: cycle %d has no control\n", name, r->cycle);
            return -1;
        }
        return 1;
    }
    return 0;
}

int main(int argc, char **argv)
{
    FILE *fr, *ft;
    row a, b;
    double tol_abs, tol_rel, worst_abs = 0, worst_frac = 0;
    int n = 0, identical = 0, controls = 0, over = 0, status_diff = 0, worst_cycle = -1, ra, rb;
    char *e1 = NULL, *e2 = NULL;
    if (argc != 5) {
        fprintf(stderr, "usage: loop_compare REF.txt TARGET.txt ABS_TOL REL_TOL\n");
        return 2;
    }
    tol_abs = strtod(argv[3], &e1);
    tol_rel = strtod(argv[4], &e2);
    if (*e1 || *e2 || !(tol_abs >= 0) || !(tol_rel >= 0)) {
        fprintf(stderr, "loop_compare: the tolerances must be numbers >= 0\n");
        return 2;
    }
    fr = fopen(argv[1], "r");
    ft = fopen(argv[2], "r");
    if (!fr || !ft) {
        fprintf(stderr, "loop_compare: cannot read %s\n", !fr ? argv[1] : argv[2]);
        return 2;
    }
    for (;;) {
        int i;
        ra = read_row(fr, argv[1], n, &a);
        rb = read_row(ft, argv[2], n, &b);
        if (ra < 0 || rb < 0)
            return 2;
        if (ra == 0 || rb == 0)
            break;
        if (a.cycle != b.cycle || a.nu != b.nu) {
            fprintf(stderr, "loop_compare: cycle %d of %s against cycle %d of %s (or different control counts)\n",
                    a.cycle, argv[1], b.cycle, argv[2]);
            return 2;
        }
        status_diff += a.status != b.status;
        for (i = 0; i < a.nu; ++i) {
            const double d = fabs(b.u[i] - a.u[i]), tol = tol_abs + tol_rel * fabs(a.u[i]);
            const double frac = tol > 0 ? d / tol : (d > 0 ? (double)INFINITY : 0.0);
            ++controls;
            identical += a.bits[i] == b.bits[i];
            if (!(d <= tol)) {
                if (over < 5)
                    fprintf(stderr, "loop_compare: cycle %d u[%d]: %.9g against %.9g (x86-64), off by %.3g\n", a.cycle, i,
                            b.u[i], a.u[i], d);
                ++over;
            }
            if (d > worst_abs || d != d)
                worst_abs = d;
            if (frac > worst_frac || frac != frac) {
                worst_frac = frac;
                worst_cycle = a.cycle;
            }
        }
        ++n;
    }
    if (ra != rb) {
        fprintf(stderr, "loop_compare: %s has %s cycles than %s\n", argv[2], ra ? "fewer" : "more", argv[1]);
        return 1;
    }
    if (n == 0) {
        fprintf(stderr, "loop_compare: no cycle lines in %s\n", argv[1]);
        return 2;
    }
    printf("loop_compare: %d cycles, %d controls, %d bit-identical; largest deviation %.3g (%.3g of the tolerance "
           "%g + %g |u|, cycle %d); statuses differ in %d cycles; %d controls over the tolerance\n",
           n, controls, identical, worst_abs, worst_frac, tol_abs, tol_rel, worst_cycle, status_diff, over);
    return over ? 1 : 0;
}
