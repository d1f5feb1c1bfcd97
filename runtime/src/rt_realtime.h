/* rt_realtime.h - real-time settings for the board (SCHED_FIFO, mlockall, CPU affinity). */
#ifndef RT_REALTIME_H
#define RT_REALTIME_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Each returns 0 on success, -1 with a message in msg (what failed, why, and how to permit it). A
 * failure is not fatal: the runtime reports it and goes on without the setting. */
int rt_set_fifo_priority(int priority, char *msg, size_t n);
int rt_lock_memory(char *msg, size_t n);
int rt_set_cpu(int cpu, char *msg, size_t n);

#ifdef __cplusplus
}
#endif

#endif
