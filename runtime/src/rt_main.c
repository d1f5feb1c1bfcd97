/* rt_main.c - nmpc_runtime: the UDP loop around rt_server (docs/runtime.md, docs/protocol.md). C99 + POSIX;
 * on Linux also a socket filter (the pinned ECU only), kernel receive time stamps and the socket's drop
 * counter. */
#if defined(__linux__)
#define _GNU_SOURCE
#else
#define _POSIX_C_SOURCE 200809L
#endif
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <time.h>
#include <unistd.h>
#if defined(__linux__)
#include <linux/filter.h>
#endif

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

/* At most this many dropped datagrams per second get a line in the per-cycle log (foreign ones never do);
 * the rest are counted in the summary line on stderr, at most one per second. */
#define DROP_LINES_PER_S 20

/* Kernel-side filtering and stamping. Returns a warning (or NULL): the runtime goes on without. */
static const char *setup_socket(int fd, const rt_options *o)
{
#if defined(__linux__)
    int one = 1, prio = 6; /* TC_PRIO_INTERACTIVE: the replies go out ahead of bulk traffic */
    if (setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one) != 0)
        return "SO_TIMESTAMPNS not available: deadlines run from the read, not from the arrival";
    setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one);
    setsockopt(fd, SOL_SOCKET, SO_PRIORITY, &prio, sizeof prio);
    if (strcmp(o->ecu_addr, "any") != 0) {
        /* classic BPF: accept IPv4 source == ECU (and UDP source port == ECU port), drop the rest before
         * it takes queue space; the socket's drop counter (SO_RXQ_OVFL) counts what it drops */
        struct in_addr a;
        struct sock_filter code[6];
        struct sock_fprog prog;
        unsigned short n = 0;
        inet_pton(AF_INET, o->ecu_addr, &a);
        code[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_ABS, (unsigned)SKF_NET_OFF + 12u);
        code[n++] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, ntohl(a.s_addr), 0,
                                                 o->ecu_port >= 0 ? 3 : 1);
        if (o->ecu_port >= 0) {
            code[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_H | BPF_ABS, 0); /* UDP source port */
            code[n++] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, (unsigned)o->ecu_port, 0, 1);
        }
        code[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, 0xFFFFFFFFu);
        code[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, 0);
        prog.len = n;
        prog.filter = code;
        if (setsockopt(fd, SOL_SOCKET, SO_ATTACH_FILTER, &prog, sizeof prog) != 0)
            return "SO_ATTACH_FILTER failed: foreign datagrams are filtered in user space only";
    }
    return NULL;
#else
    (void)fd;
    (void)o;
    return "no kernel socket filter or receive time stamps on this system";
#endif
}

/* One datagram with its arrival time on rt_now()'s clock and the socket's drop counter (if the kernel
 * gives them; else the time of the read and *drops unchanged). */
static ssize_t receive(int fd, uint8_t *buf, size_t cap, struct sockaddr_storage *src, socklen_t *slen,
                       double *t_arrival, unsigned long long *drops)
{
    struct iovec iov;
    struct msghdr m;
    union {
        char buf[256];
        struct cmsghdr align;
    } ctl;
    ssize_t got;
    iov.iov_base = buf;
    iov.iov_len = cap;
    memset(&m, 0, sizeof m);
    m.msg_name = src;
    m.msg_namelen = sizeof *src;
    m.msg_iov = &iov;
    m.msg_iovlen = 1;
    m.msg_control = ctl.buf;
    m.msg_controllen = sizeof ctl.buf;
    got = recvmsg(fd, &m, MSG_DONTWAIT);
    *t_arrival = rt_now();
    *slen = m.msg_namelen;
    if (got < 0)
        return got;
#if defined(__linux__)
    {
        struct cmsghdr *c;
        for (c = CMSG_FIRSTHDR(&m); c; c = CMSG_NXTHDR(&m, c)) {
            if (c->cmsg_level != SOL_SOCKET)
                continue;
            if (c->cmsg_type == SCM_TIMESTAMPNS) {
                struct timespec ts, now;
                double age;
                memcpy(&ts, CMSG_DATA(c), sizeof ts);
                clock_gettime(CLOCK_REALTIME, &now);
                age = (double)(now.tv_sec - ts.tv_sec) + 1e-9 * (double)(now.tv_nsec - ts.tv_nsec);
                if (age > 0 && age < 3600.0) /* a step of the wall clock is ignored */
                    *t_arrival -= age;
            } else if (c->cmsg_type == SO_RXQ_OVFL) {
                uint32_t k;
                memcpy(&k, CMSG_DATA(c), sizeof k);
                /* a 32-bit counter since the socket opened: extend it to 64 bits */
                *drops += (uint32_t)(k - (uint32_t)*drops);
            }
        }
    }
#endif
    return got;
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
    double next_stats, next_summary;
    const char *warning;
    int failed = 0;
    unsigned long long kernel_drops = 0, last_foreign = 0, last_kernel = 0, unlogged = 0, drop_lines = 0;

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
    warning = setup_socket(fd, &opt);
    if (warning)
        fprintf(stderr, "nmpc_runtime: warning: %s\n", warning);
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
            rt_log_close(&log);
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
    next_summary = rt_now() + 1.0;
    while (!g_stop && !failed) {
        struct pollfd p;
        int burst;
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
        if (rt_now() >= next_summary) { /* drops of the last second: one line, only if there were any */
            const rt_counters *c = rt_server_counters(srv);
            const unsigned long long foreign = c->drop[RT_DROP_FOREIGN] - last_foreign;
            const unsigned long long kernel = c->kernel_drops - last_kernel;
            if (foreign || kernel || unlogged)
                fprintf(stderr, "nmpc_runtime: dropped in the last second: foreign=%llu kernel=%llu unlogged=%llu "
                        "(totals: dropped=%llu kernel_drops=%llu)\n", foreign, kernel, unlogged, c->dropped,
                        c->kernel_drops);
            last_foreign = c->drop[RT_DROP_FOREIGN];
            last_kernel = c->kernel_drops;
            unlogged = drop_lines = 0;
            next_summary = rt_now() + 1.0;
        }
        if (rc == 0)
            continue;
        /* a burst of queued datagrams without a poll() each; the checks above run between bursts */
        for (burst = 0; burst < 64 && !g_stop; ++burst) {
            struct sockaddr_storage src;
            socklen_t slen = sizeof src;
            ssize_t got;
            double t_rx;
            size_t n;
            rt_cycle_record rec;
            got = receive(fd, rx, sizeof rx, &src, &slen, &t_rx, &kernel_drops);
            rt_server_set_kernel_drops(srv, kernel_drops);
            if (got < 0) {
                if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK || errno == ECONNREFUSED)
                    break;
                fprintf(stderr, "nmpc_runtime: recvmsg: %s\n", strerror(errno));
                failed = 1;
                break;
            }
            n = rt_server_handle(srv, rx, (size_t)got, (struct sockaddr *)&src, slen, t_rx, tx, sizeof tx, &rec);
            if (n > 0 && sendto(fd, tx, n, 0, (struct sockaddr *)&src, slen) < 0)
                fprintf(stderr, "nmpc_runtime: sendto: %s\n", strerror(errno));
            if (have_log && (rec.accepted || rec.drop_reason != RT_DROP_FOREIGN)) {
                if (!rec.accepted && drop_lines >= DROP_LINES_PER_S) {
                    unlogged++;
                } else {
                    drop_lines += !rec.accepted;
                    rt_server_format_record(&rec, line, sizeof line);
                    if (rt_log_line(&log, line) < 0)
                        fprintf(stderr, "nmpc_runtime: --log %s: %s failed: %s; the per-cycle log stops here\n",
                                opt.log_path, log.what, strerror(log.failed));
                }
            }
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
