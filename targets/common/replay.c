/* replay.c - replays the recorded HCCI loop through the generated observer and solver (replay.h).
 * Freestanding apart from the generated code: no stdio, no heap; the solver struct is static. */
#include "replay.h"

#include <stdint.h>
#include <string.h>

static hcci_solver solver; /* the solver's whole state: the image's bss */
static hcci_model observer;

char *replay_put_str(char *p, const char *s)
{
    while (*s)
        *p++ = *s++;
    *p = 0;
    return p;
}

char *replay_put_uint(char *p, unsigned long long v)
{
    char tmp[24];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v);
    while (n)
        *p++ = tmp[--n];
    *p = 0;
    return p;
}

static char *put_int(char *p, int v)
{
    if (v < 0) {
        *p++ = '-';
        return replay_put_uint(p, (unsigned long long)-(long long)v);
    }
    return replay_put_uint(p, (unsigned long long)v);
}

/* the value's bits in hex, most significant first (8 digits for float, 16 for double): the number,
 * not the memory order, so big- and little-endian targets print the same */
static char *put_bits(char *p, hcci_real x)
{
    static const char hex[] = "0123456789abcdef";
    uint64_t v;
    int i;
    if (sizeof x == sizeof(uint32_t)) {
        uint32_t w;
        memcpy(&w, &x, sizeof w);
        v = w;
    } else {
        memcpy(&v, &x, sizeof v);
    }
    for (i = (int)(2 * sizeof x) - 1; i >= 0; --i)
        *p++ = hex[(v >> (4 * i)) & 15u];
    *p = 0;
    return p;
}

int replay_run(void)
{
    hcci_real u[HCCI_NU];
    unsigned long long imin = ~0ull, imax = 0, isum = 0;
    int k, i, failed = 0, n_status[8] = {0};
    char line[160], *p;
    hcci_solver_init(&solver);
    hcci_model_init(&observer);
    for (k = 0; k < replay_cycles; ++k) {
        unsigned long long t0, t1;
        int st;
        t0 = target_ticks();
        hcci_model_observe(&observer, replay_u_in[k], replay_y[k], NULL);
        hcci_solver_set_initial_state(&solver, observer.x, observer.y_prev, replay_u_in[k]);
        hcci_solver_set_reference_all(&solver, replay_ref[k]);
        st = hcci_solver_solve(&solver);
        hcci_solver_get_control(&solver, u);
        t1 = target_ticks();
        failed += st == HCCI_NAN_DETECTED;
        n_status[st >= 0 && st < 8 ? st : 7]++; /* 6 is unused */
        p = replay_put_str(line, "cycle ");
        p = put_int(p, k);
        p = replay_put_str(p, " status ");
        p = put_int(p, st);
        p = replay_put_str(p, " u");
        for (i = 0; i < HCCI_NU; ++i) {
            *p++ = ' ';
            p = put_bits(p, u[i]);
        }
        if (target_instructions_per_tick) {
            const unsigned long long n = (t1 - t0) * target_instructions_per_tick;
            imin = n < imin ? n : imin;
            imax = n > imax ? n : imax;
            isum += n;
            p = replay_put_str(p, " instructions ");
            p = replay_put_uint(p, n);
        }
        replay_put_str(p, "\n");
        target_puts(line);
    }
    p = replay_put_str(line, "summary cycles ");
    p = put_int(p, replay_cycles);
    p = replay_put_str(p, " statuses");
    for (i = 0; i < 8; ++i) {
        *p++ = ' ';
        p = put_int(p, n_status[i]);
    }
    if (target_instructions_per_tick && replay_cycles > 0) {
        p = replay_put_str(p, " instructions min ");
        p = replay_put_uint(p, imin);
        p = replay_put_str(p, " mean ");
        p = replay_put_uint(p, isum / (unsigned)replay_cycles);
        p = replay_put_str(p, " max ");
        p = replay_put_uint(p, imax);
    }
    replay_put_str(p, "\n");
    target_puts(line);
    return failed;
}
