/* rt_main.c - nmpc_runtime: the UDP loop around rt_server (docs/runtime.md, docs/protocol.md). C99 + POSIX. */
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "rt_log.h"
#include "rt_options.h"
#include "rt_realtime.h"
#include "rt_server.h"

static volatile sig_atomic_t g_stop = 0;
static volatile sig_atomic_t g_signal = 0;

static void on_signal(int sig)
{
    g_stop = 1;
    g_signal = sig;
}

static int install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: a blocked poll() returns EINTR */
    if (sigaction(SIGINT, &sa, NULL) || sigaction(SIGTERM, &sa, NULL))
        return -1;
    signal(SIGPIPE, SIG_IGN);
    return 0;
}

int main(int argc, char **argv)
{
    rt_options opt;
    char err[2048], line[2048];
    rt_server *srv;
    rt_log log;
    int fd, have_log = 0, rc;
    struct sockaddr_in addr;
    socklen_t alen;
    uint8_t rx[NMPC_PROTO_MAX_DATAGRAM + 64], tx[NMPC_PROTO_MAX_DATAGRAM];
    double next_stats;

    rt_options_defaults(&opt);
    rc = rt_options_parse(argc, argv, &opt, err, sizeof err);
    if (rc == 1) {
        fputs(err, stdout);
        return 0;
    }
    if (rc != 0) {
        fprintf(stderr, "nmpc_runtime: %s\n", err);
        return 2;
    }
    if (install_signals()) {
        fprintf(stderr, "nmpc_runtime: cannot install signal handlers: %s\n", strerror(errno));
        return 1;
    }

    /* real-time settings before any thread exists (the solver thread inherits them) */
    if (opt.cpu >= 0) {
        rc = rt_set_cpu(opt.cpu, err, sizeof err);
        fprintf(stderr, "nmpc_runtime: %s%s\n", rc ? "warning: " : "", err);
    }
    if (opt.rt_priority > 0) {
        rc = rt_set_fifo_priority(opt.rt_priority, err, sizeof err);
        fprintf(stderr, "nmpc_runtime: %s%s\n", rc ? "warning: " : "", err);
    }

    srv = rt_server_create(&opt, err, sizeof err);
    if (!srv) {
        fprintf(stderr, "nmpc_runtime: %s\n", err);
        return 1;
    }

    fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) {
        fprintf(stderr, "nmpc_runtime: socket: %s\n", strerror(errno));
        rt_server_destroy(srv);
        return 1;
    }
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_port = htons((uint16_t)opt.port);
    inet_pton(AF_INET, opt.bind_addr, &addr.sin_addr);
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) != 0) {
        fprintf(stderr, "nmpc_runtime: bind %s:%d: %s\n", opt.bind_addr, opt.port, strerror(errno));
        close(fd);
        rt_server_destroy(srv);
        return 1;
    }
    alen = sizeof addr;
    getsockname(fd, (struct sockaddr *)&addr, &alen);

    if (opt.log_path[0]) {
        rt_server_log_header(srv, line, sizeof line);
        if (rt_log_open(&log, opt.log_path, opt.log_max_bytes, line) != 0) {
            fprintf(stderr, "nmpc_runtime: --log %s: cannot open: %s\n", opt.log_path, strerror(errno));
            close(fd);
            rt_server_destroy(srv);
            return 1;
        }
        have_log = 1;
    }
    /* lock memory last: everything the loop uses is allocated now */
    if (opt.mlockall) {
        rc = rt_lock_memory(err, sizeof err);
        fprintf(stderr, "nmpc_runtime: %s%s\n", rc ? "warning: " : "", err);
    }
    if (opt.port_file[0]) {
        char tmp[RT_PATH_MAX + 8];
        FILE *pf;
        snprintf(tmp, sizeof tmp, "%s.tmp", opt.port_file);
        pf = fopen(tmp, "w");
        if (!pf || fprintf(pf, "%u\n", (unsigned)ntohs(addr.sin_port)) < 0 || fclose(pf) != 0 ||
            rename(tmp, opt.port_file) != 0) {
            fprintf(stderr, "nmpc_runtime: --port-file %s: cannot write: %s\n", opt.port_file, strerror(errno));
            close(fd);
            rt_server_destroy(srv);
            return 1;
        }
    }
    if (!opt.quiet) {
        char ecu[96];
        if (opt.ecu_port >= 0)
            snprintf(ecu, sizeof ecu, "%s:%d", opt.ecu_addr, opt.ecu_port);
        else
            snprintf(ecu, sizeof ecu, "%s", opt.ecu_addr);
        fprintf(stderr, "nmpc_runtime: spec %s (%s), NY=%u NU=%u stages=%u, listening on %s:%u, ECU %s, "
                "deadline %.3f ms\n", rt_server_spec_name(), rt_server_spec_hash(),
                (unsigned)rt_server_layout(srv)->ny, (unsigned)rt_server_layout(srv)->nu,
                (unsigned)rt_server_layout(srv)->n_ref, opt.bind_addr, (unsigned)ntohs(addr.sin_port), ecu,
                opt.deadline_ms);
    }

    next_stats = opt.stats_interval_s > 0 ? rt_now() + opt.stats_interval_s : 0;
    while (!g_stop) {
        struct pollfd p;
        struct sockaddr_storage src;
        socklen_t slen = sizeof src;
        ssize_t got;
        double t_rx;
        size_t n;
        rt_cycle_record rec;
        p.fd = fd;
        p.events = POLLIN;
        p.revents = 0;
        rc = poll(&p, 1, 200);
        if (rc < 0) {
            if (errno == EINTR)
                continue;
            fprintf(stderr, "nmpc_runtime: poll: %s\n", strerror(errno));
            break;
        }
        if (next_stats > 0 && rt_now() >= next_stats) {
            rt_server_format_stats(srv, line, sizeof line);
            if (!opt.quiet)
                fprintf(stderr, "nmpc_runtime: stats %s\n", line);
            next_stats += opt.stats_interval_s;
        }
        if (rc == 0)
            continue;
        got = recvfrom(fd, rx, sizeof rx, 0, (struct sockaddr *)&src, &slen);
        t_rx = rt_now();
        if (got < 0) {
            if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK || errno == ECONNREFUSED)
                continue;
            fprintf(stderr, "nmpc_runtime: recvfrom: %s\n", strerror(errno));
            break;
        }
        n = rt_server_handle(srv, rx, (size_t)got, (struct sockaddr *)&src, slen, t_rx, tx, sizeof tx, &rec);
        if (n > 0 && sendto(fd, tx, n, 0, (struct sockaddr *)&src, slen) < 0)
            fprintf(stderr, "nmpc_runtime: sendto: %s\n", strerror(errno));
        if (have_log) {
            rt_server_format_record(&rec, line, sizeof line);
            rt_log_line(&log, line);
        }
    }

    rt_server_format_stats(srv, line, sizeof line);
    if (have_log)
        rt_log_close(&log);
    close(fd);
    rt_server_destroy(srv);
    printf("nmpc_runtime: final %s%s\n", line, g_signal == SIGINT ? " signal=SIGINT" : g_signal == SIGTERM ? " signal=SIGTERM" : "");
    fflush(stdout);
    return 0;
}
