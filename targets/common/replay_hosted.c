/* replay_hosted.c - the replay (replay.h) as a hosted program: the x86-64 reference and the big-endian
 * PowerPC run under qemu-ppc. No tick counter (instruction counts come from the Cortex-M images). */
#include <stdio.h>

#include "replay.h"

const unsigned target_instructions_per_tick = 0;

void target_puts(const char *s) { fputs(s, stdout); }

unsigned long long target_ticks(void) { return 0; }

int main(void) { return replay_run() ? 1 : 0; }
