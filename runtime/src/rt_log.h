/* rt_log.h - per-cycle CSV log with a bounded size (one rotation: <path> and <path>.1). */
#ifndef RT_LOG_H
#define RT_LOG_H

#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    FILE *f;
    char path[520], old_path[524];
    long long max_bytes, bytes;
    char header[1024];
    int failed; /* errno of the first failure (0: none); nothing is written after one */
    char what[16]; /* the call that failed: "write", "flush", "rotate", "open" */
} rt_log;

/* Opens the log for appending: an existing file with the same header line is continued, one with another
 * header (or a file too large to continue) is first rotated to <path>.1. Writes the header into a new
 * file. Returns 0 or -1 (errno set). */
int rt_log_open(rt_log *l, const char *path, long long max_bytes, const char *header);
/* Appends one line (without the newline) and flushes it to the kernel; rotates to <path>.1 first when the
 * file would exceed max_bytes, so the two files together never hold more than 2 * max_bytes. Returns 0,
 * or -1 on the first failure (l->failed, l->what; later calls do nothing and return 1). */
int rt_log_line(rt_log *l, const char *line);
void rt_log_close(rt_log *l);

#ifdef __cplusplus
}
#endif

#endif
