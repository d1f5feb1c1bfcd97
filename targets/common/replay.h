/* replay.h - the recorded closed loop of the embedded targets (targets/README.md).
 *
 * The x86-64 host runs the HCCI closed loop (loop_record.c) and writes, per cycle, what the controller
 * received: the applied input u_in (the observer's input), the measurement y and the output reference.
 * A target replays these inputs through the generated observer and solver (replay_run) and prints one
 * line per cycle with the control's exact bits, so that loop_compare.c can compare every control with
 * the x86-64 build's. The replay needs no heap and no stdio: the platform provides the two hooks below.
 */
#ifndef NMPC_TARGETS_REPLAY_H
#define NMPC_TARGETS_REPLAY_H

#include "hcci_solver.h"

/* the recorded inputs (a file written by loop_record, linked into the image) */
extern const int replay_cycles;
extern const hcci_real replay_u_in[][HCCI_NU];
extern const hcci_real replay_y[][HCCI_NY];
extern const hcci_real replay_ref[][HCCI_NY];

/* platform hooks: write a NUL-terminated string; a monotonic tick counter (0 where there is none) and
 * the number of instructions one tick stands for (0: ticks are not instructions) */
void target_puts(const char *s);
unsigned long long target_ticks(void);
extern const unsigned target_instructions_per_tick;

/* Replays every recorded cycle; returns the number of cycles with HCCI_NAN_DETECTED. Output lines
 * (loop_compare.c reads them; BITS: the control's bits in hex, 8 digits for float, 16 for double):
 *   cycle K status S u BITS BITS BITS [instructions I]
 *   summary cycles K statuses N0 N1 ... N7 [instructions min I mean I max I]
 * (Ns: the cycles with status s, nmpc_solver.h) */
int replay_run(void);

/* formatting without stdio (shared with the platforms) */
char *replay_put_uint(char *p, unsigned long long v);
char *replay_put_str(char *p, const char *s);

#endif
