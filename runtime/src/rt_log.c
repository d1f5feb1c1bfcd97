/* rt_log.c - bounded CSV log. C99 + POSIX. */
#define _POSIX_C_SOURCE 200809L
#include "rt_log.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

static int fail(rt_log *l, const char *what)
{
    l->failed = errno ? errno : EIO;
    snprintf(l->what, sizeof l->what, "%s", what);
    if (l->f)
        fclose(l->f);
    l->f = NULL;
    return -1;
}

/* a new file with the header line */
static int start_file(rt_log *l)
{
    l->f = fopen(l->path, "w");
    if (!l->f)
        return -1;
    if (fprintf(l->f, "%s\n", l->header) < 0 || fflush(l->f) != 0)
        return -1;
    l->bytes = (long long)strlen(l->header) + 1;
    return 0;
}

/* 1 if the file at path starts with exactly the header line */
static int has_header(const rt_log *l)
{
    char first[sizeof l->header + 2];
    FILE *f = fopen(l->path, "r");
    int same;
    if (!f)
        return 0;
    same = fgets(first, sizeof first, f) != NULL && strlen(first) == strlen(l->header) + 1 &&
           !strncmp(first, l->header, strlen(l->header)) && first[strlen(l->header)] == '\n';
    fclose(f);
    return same;
}

int rt_log_open(rt_log *l, const char *path, long long max_bytes, const char *header)
{
    struct stat st;
    memset(l, 0, sizeof *l);
    if (strlen(path) >= sizeof l->path || strlen(header) >= sizeof l->header) {
        errno = ENAMETOOLONG;
        return -1;
    }
    strcpy(l->path, path);
    snprintf(l->old_path, sizeof l->old_path, "%s.1", path);
    strcpy(l->header, header);
    l->max_bytes = max_bytes;
    if (stat(path, &st) == 0 && st.st_size > 0) {
        if (has_header(l) && (long long)st.st_size < max_bytes) {
            l->f = fopen(path, "a");
            if (!l->f)
                return -1;
            l->bytes = (long long)st.st_size;
            return 0;
        }
        if (rename(path, l->old_path) != 0)
            return -1;
    }
    return start_file(l);
}

int rt_log_line(rt_log *l, const char *line)
{
    const long long n = (long long)strlen(line) + 1;
    if (l->failed || !l->f)
        return 1;
    errno = 0;
    if (l->bytes + n > l->max_bytes) {
        if (fclose(l->f) != 0) {
            l->f = NULL;
            return fail(l, "close");
        }
        l->f = NULL;
        if (rename(l->path, l->old_path) != 0 || start_file(l) != 0)
            return fail(l, "rotate");
    }
    if (fputs(line, l->f) < 0 || fputc('\n', l->f) == EOF)
        return fail(l, "write");
    if (fflush(l->f) != 0)
        return fail(l, "flush");
    l->bytes += n;
    return 0;
}

void rt_log_close(rt_log *l)
{
    if (l->f)
        fclose(l->f);
    l->f = NULL;
}
