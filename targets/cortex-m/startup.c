/* startup.c - startup, semihosting and tick counter of the Cortex-M test images (targets/README.md),
 * written for this project: the vector table, the reset handler (FPU on, .data copied, .bss zeroed,
 * stack painted), semihosting output and exit (the "bkpt 0xab" interface of Arm's semihosting
 * specification, which QEMU implements with -semihosting-config enable=on), and SysTick as the tick
 * counter of replay.h.
 *
 * Instruction counts: QEMU's -icount shift=0 advances the virtual clock by 1 ns per guest instruction;
 * SysTick counts the mps2 boards' 25 MHz processor clock of that virtual time, so one tick is 40
 * instructions (checked at start-up by a loop of known length: the "calibration" line). They are
 * instruction counts, not times: QEMU models no pipeline, cache or wait state. */
#include <stdint.h>

#include "replay.h"

#ifndef TARGET_NAME
#define TARGET_NAME "cortex-m"
#endif

extern uint32_t __data_load[], __data_start[], __data_end[], __bss_start[], __bss_end[];
extern uint32_t __stack_limit[], __stack_top[];
int main(void);

#define REG32(a) (*(volatile uint32_t *)(a))
#define SCB_CPACR REG32(0xE000ED88u)
#define SYST_CSR REG32(0xE000E010u)
#define SYST_RVR REG32(0xE000E014u)
#define SYST_CVR REG32(0xE000E018u)
#define STACK_PAINT 0x5A5A5A5Au

/* ---- semihosting ---- */
#define SH_SYS_WRITE0 0x04
#define SH_SYS_EXIT 0x18
#define SH_ADP_STOPPED_APPLICATION_EXIT 0x20026u /* QEMU's exit status 0 */
#define SH_ADP_STOPPED_RUNTIME_ERROR 0x20023u    /* exit status 1 */

static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void target_puts(const char *s) { (void)semihost(SH_SYS_WRITE0, s); }

static void __attribute__((noreturn)) target_exit(int failed)
{
    for (;;)
        (void)semihost(SH_SYS_EXIT, (const void *)(uintptr_t)(failed ? SH_ADP_STOPPED_RUNTIME_ERROR
                                                                     : SH_ADP_STOPPED_APPLICATION_EXIT));
}

/* ---- ticks: SysTick on the processor clock, 2^24 ticks per wrap, wraps counted by its interrupt ---- */
const unsigned target_instructions_per_tick = 40; /* 1 ns per instruction, 25 MHz */
static volatile uint32_t systick_wraps;

static void systick_handler(void) { ++systick_wraps; }

unsigned long long target_ticks(void)
{
    uint32_t w1, v, w2;
    do {
        w1 = systick_wraps;
        v = SYST_CVR;
        w2 = systick_wraps;
    } while (w1 != w2);
    return ((unsigned long long)w1 << 24) + (0xFFFFFFu - v);
}

/* ---- faults ---- */
static void fault_handler(void)
{
    target_puts("fault: an exception other than SysTick was taken\n");
    target_exit(1);
}

/* ---- reset ---- */
void reset_handler(void);

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)__stack_top, /* initial SP */
    reset_handler,
    fault_handler, /* NMI */
    fault_handler, /* HardFault */
    fault_handler, /* MemManage */
    fault_handler, /* BusFault */
    fault_handler, /* UsageFault */
    0, 0, 0, 0,
    fault_handler, /* SVCall */
    fault_handler, /* DebugMonitor */
    0,
    fault_handler, /* PendSV */
    systick_handler,
};

void __attribute__((noreturn)) reset_handler(void)
{
    volatile uint32_t *p;
    const uint32_t *q;
    uint32_t *sp;
    SCB_CPACR |= 0xFu << 20; /* CP10 and CP11 full access: the FPU, before any floating-point code */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    for (p = __data_start, q = __data_load; p < __data_end;)
        *p++ = *q++;
    for (p = __bss_start; p < __bss_end;)
        *p++ = 0;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (p = __stack_limit; p < sp - 16;) /* the stack below this frame, for the high-water mark */
        *p++ = STACK_PAINT;
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0;
    SYST_CSR = 7u; /* enable, interrupt on wrap, processor clock */
    while (SYST_CVR == 0) /* until the first reload from SYST_RVR */
        ;
    target_exit(main());
}

/* ---- the test ---- */
static char *put_line(char *p, const char *a, unsigned long long v, const char *b)
{
    p = replay_put_str(p, a);
    p = replay_put_uint(p, v);
    return replay_put_str(p, b);
}

int main(void)
{
    const uint32_t loops = 1000000u;
    unsigned long long t0, t1;
    const uint32_t *w;
    char line[128], *p;
    int failed;
    uint32_t n = loops;
    target_puts("target " TARGET_NAME "\n");
    /* calibration: 1 + 2 * loops instructions (mov, then subs + bne per pass) */
    t0 = target_ticks();
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    t1 = target_ticks();
    p = put_line(line, "calibration: ", 2ull * loops + 1, " instructions in ");
    put_line(p, "", t1 - t0, " ticks\n");
    target_puts(line);
    failed = replay_run();
    for (w = __stack_limit; w < __stack_top && *w == STACK_PAINT;)
        ++w;
    p = put_line(line, "stack used ", (unsigned long long)((uintptr_t)__stack_top - (uintptr_t)w), " bytes of ");
    put_line(p, "", (unsigned long long)((uintptr_t)__stack_top - (uintptr_t)__stack_limit), "\n");
    target_puts(line);
    return failed;
}
