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
    unsigned long lines_since_flush;
    int failed;
} rt_log;

/* Opens (truncates) the log and writes the header line; returns 0 or -1 (errno set). */
int rt_log_open(rt_log *l, const char *path, long long max_bytes, const char *header);
/* Appends one line (without the newline); rotates to <path>.1 first when the file would exceed
 * max_bytes, so the two files together never hold more than 2 * max_bytes. */
void rt_log_line(rt_log *l, const char *line);
void rt_log_close(rt_log *l);

#ifdef __cplusplus
}
#endif

#endif
