/* rt_realtime.c - SCHED_FIFO, mlockall and CPU affinity. POSIX; the affinity call is Linux's
 * sched_setaffinity (the only non-POSIX call of the runtime, hence _GNU_SOURCE in this file only). */
#if defined(__linux__)
#define _GNU_SOURCE
#else
#define _POSIX_C_SOURCE 200809L
#endif
#include "rt_realtime.h"

#include <errno.h>
#include <sched.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>

static const char *permission_hint(int e)
{
    return e == EPERM ? " (needs root, CAP_SYS_NICE, or an rtprio limit in /etc/security/limits.conf; "
                        "see docs/runtime.md)"
                      : "";
}

int rt_set_fifo_priority(int priority, char *msg, size_t n)
{
    struct sched_param sp;
    int lo = sched_get_priority_min(SCHED_FIFO), hi = sched_get_priority_max(SCHED_FIFO);
    if (priority < lo || priority > hi) {
        snprintf(msg, n, "rt-priority %d: outside SCHED_FIFO's range %d..%d", priority, lo, hi);
        return -1;
    }
    memset(&sp, 0, sizeof sp);
    sp.sched_priority = priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
        const int e = errno;
        snprintf(msg, n, "rt-priority %d: sched_setscheduler(SCHED_FIFO) failed: %s%s; running with the default "
                 "scheduler", priority, strerror(e), permission_hint(e));
        return -1;
    }
    snprintf(msg, n, "SCHED_FIFO priority %d", priority);
    return 0;
}

int rt_lock_memory(char *msg, size_t n)
{
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
        const int e = errno;
        snprintf(msg, n, "mlockall: failed: %s%s; memory stays pageable", strerror(e),
                 e == EPERM || e == ENOMEM ? " (needs CAP_IPC_LOCK or a memlock limit of 'unlimited'; see "
                                             "docs/runtime.md)" : "");
        return -1;
    }
    snprintf(msg, n, "memory locked (mlockall)");
    return 0;
}

int rt_set_cpu(int cpu, char *msg, size_t n)
{
#if defined(__linux__)
    cpu_set_t set;
    if (cpu < 0 || cpu >= CPU_SETSIZE) {
        snprintf(msg, n, "cpu %d: out of range", cpu);
        return -1;
    }
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) {
        const int e = errno;
        snprintf(msg, n, "cpu %d: sched_setaffinity failed: %s%s; running on any CPU", cpu, strerror(e),
                 e == EINVAL ? " (no such CPU online, or excluded by the cpuset)" : permission_hint(e));
        return -1;
    }
    snprintf(msg, n, "pinned to CPU %d", cpu);
    return 0;
#else
    snprintf(msg, n, "cpu %d: CPU affinity is only supported on Linux; running on any CPU", cpu);
    return -1;
#endif
}
