/* rt_log.c - bounded CSV log. C99 + POSIX. */
#define _POSIX_C_SOURCE 200809L
#include "rt_log.h"

#include <stdio.h>
#include <string.h>

static int start_file(rt_log *l)
{
    l->f = fopen(l->path, "w");
    if (!l->f)
        return -1;
    setvbuf(l->f, NULL, _IOFBF, 1 << 16);
    l->bytes = (long long)fprintf(l->f, "%s\n", l->header);
    return 0;
}

int rt_log_open(rt_log *l, const char *path, long long max_bytes, const char *header)
{
    memset(l, 0, sizeof *l);
    if (strlen(path) >= sizeof l->path || strlen(header) >= sizeof l->header)
        return -1;
    strcpy(l->path, path);
    snprintf(l->old_path, sizeof l->old_path, "%s.1", path);
    strcpy(l->header, header);
    l->max_bytes = max_bytes;
    return start_file(l);
}

void rt_log_line(rt_log *l, const char *line)
{
    const long long n = (long long)strlen(line) + 1;
    if (!l->f || l->failed)
        return;
    if (l->bytes + n > l->max_bytes) {
        fclose(l->f);
        l->f = NULL;
        if (rename(l->path, l->old_path) != 0 || start_file(l) != 0) {
            l->failed = 1;
            return;
        }
    }
    if (fputs(line, l->f) < 0 || fputc('\n', l->f) == EOF) {
        l->failed = 1;
        return;
    }
    l->bytes += n;
    if (++l->lines_since_flush >= 64) {
        fflush(l->f);
        l->lines_since_flush = 0;
    }
}

void rt_log_close(rt_log *l)
{
    if (l->f)
        fclose(l->f);
    l->f = NULL;
}
