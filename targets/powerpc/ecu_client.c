/* ecu_client.c - a minimal big-endian ECU for the PowerPC check (docs/targets.md): C99 + POSIX sockets,
 * the protocol through runtime/proto (nmpc_proto, nmpc_ecu) and the generated HCCI network as the plant.
 *   ecu_client RUNTIME_ADDR RUNTIME_PORT ECU_PORT CYCLES
 * Every cycle: step the plant with the last control, send a request (binary64: the measurement, the
 * applied input, the references of stages 0..N) from 127.0.0.1:ECU_PORT, wait up to 2 s for the reply,
 * check it (unpack, session and sequence) and apply its control. The IMEP reference alternates 2.5 /
 * 4.5 bar every 50 cycles, the other references are the spec's. Prints one summary line; exit status 0
 * only if every cycle got a valid reply without a fallback or solver failure flag.
 * (runtime/ecu_sim is the full simulator; its plant's sin/cos/pow go through glibc code paths that
 * qemu-ppc 7.2 does not emulate on any 32-bit CPU model, docs/targets.md.) */
#define _POSIX_C_SOURCE 200112L
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "hcci_solver.h"
#include "nmpc_proto.h"

#define NREF (HCCI_N + 1)

static hcci_solver defaults; /* only for the spec's default references */

static long arg_int(const char *what, const char *s, long lo, long hi)
{
    char *end = NULL;
    long v = strtol(s, &end, 10);
    if (!*s || *end || v < lo || v > hi) {
        fprintf(stderr, "ecu_client: %s must be an integer in %ld..%ld, not \"%s\"\n", what, lo, hi, s);
        exit(2);
    }
    return v;
}

int main(int argc, char **argv)
{
    struct sockaddr_in rt, me;
    nmpc_layout L;
    nmpc_ecu ecu;
    hcci_model plant;
    double u[HCCI_NU] = {0.7, 0.3, 220}, y[HCCI_NY], ref[NREF * HCCI_NY];
    uint8_t buf[NMPC_PROTO_MAX_DATAGRAM];
    long cycles, k, replies = 0, bad = 0, late = 0, missing = 0, flagged = 0;
    int fd, i, j;
    if (argc != 5) {
        fprintf(stderr, "usage: ecu_client RUNTIME_ADDR RUNTIME_PORT ECU_PORT CYCLES\n");
        return 2;
    }
    memset(&rt, 0, sizeof rt);
    rt.sin_family = AF_INET;
    rt.sin_port = htons((uint16_t)arg_int("RUNTIME_PORT", argv[2], 1, 65535));
    if (inet_pton(AF_INET, argv[1], &rt.sin_addr) != 1) {
        fprintf(stderr, "ecu_client: RUNTIME_ADDR must be an IPv4 address, not \"%s\"\n", argv[1]);
        return 2;
    }
    memset(&me, 0, sizeof me);
    me.sin_family = AF_INET;
    me.sin_port = htons((uint16_t)arg_int("ECU_PORT", argv[3], 1, 65535));
    me.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    cycles = arg_int("CYCLES", argv[4], 1, 1000000);
    fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0 || bind(fd, (struct sockaddr *)&me, sizeof me) != 0) {
        perror("ecu_client: socket/bind");
        return 1;
    }
    L.ny = HCCI_NY;
    L.nu = HCCI_NU;
    L.n_ref = NREF;
    if (nmpc_parse_hash(HCCI_SPEC_HASH, &L.spec_hash) != 0) {
        fprintf(stderr, "ecu_client: bad HCCI_SPEC_HASH\n");
        return 1;
    }
    hcci_solver_init(&defaults);
    hcci_model_init(&plant);
    nmpc_ecu_init(&ecu, 0x5eed0001u, 3);
    for (k = 0; k < cycles; ++k) {
        hcci_real v[HCCI_NV], xn[HCCI_NX], yy[HCCI_NY], ur[HCCI_NU];
        nmpc_header h, rh;
        nmpc_reply_stats st;
        double u_reply[HCCI_NU];
        size_t n;
        int got = 0;
        for (i = 0; i < HCCI_NU; ++i)
            ur[i] = (hcci_real)u[i];
        hcci_model_network_input(ur, plant.y_prev, v);
        hcci_model_step(plant.x, v, xn, yy);
        memcpy(plant.x, xn, sizeof xn);
        memcpy(plant.y_prev, yy, sizeof yy);
        for (i = 0; i < HCCI_NY; ++i)
            y[i] = (double)yy[i];
        for (j = 0; j < NREF; ++j)
            for (i = 0; i < HCCI_NY; ++i)
                ref[j * HCCI_NY + i] = i == 0 ? ((k / 50) % 2 ? 4.5 : 2.5) : (double)defaults.y_ref[0][i];
        memset(&h, 0, sizeof h);
        h.format = NMPC_FMT_F64;
        h.cycle = (uint32_t)k;
        h.flags = NMPC_REQ_ENABLE;
        nmpc_ecu_request(&ecu, &h);
        n = nmpc_pack_request(&L, &h, y, u, ref, buf, sizeof buf);
        if (n == 0 || sendto(fd, buf, n, 0, (struct sockaddr *)&rt, sizeof rt) != (ssize_t)n) {
            perror("ecu_client: send");
            return 1;
        }
        while (!got) {
            struct pollfd p;
            ssize_t r;
            p.fd = fd;
            p.events = POLLIN;
            if (poll(&p, 1, 2000) <= 0)
                break;
            r = recv(fd, buf, sizeof buf, 0);
            if (r < 0)
                continue;
            if (nmpc_unpack_reply(&L, buf, (size_t)r, &rh, u_reply, &st) != NMPC_OK) {
                ++bad;
                continue;
            }
            if (!nmpc_ecu_reply(&ecu, &rh)) {
                ++late;
                continue;
            }
            got = 1;
        }
        if (got) {
            ++replies;
            flagged += (rh.flags & (NMPC_REP_FALLBACK | NMPC_REP_SOLVER_FAIL)) != 0;
            for (i = 0; i < HCCI_NU; ++i)
                u[i] = u_reply[i];
        } else {
            ++missing;
        }
        if (nmpc_ecu_cycle_end(&ecu)) {
            fprintf(stderr, "ecu_client: session dead at cycle %ld\n", k);
            break;
        }
    }
    close(fd);
    printf("ecu_client: cycles %ld replies %ld bad %ld late %ld missing %ld fallback_or_failure %ld u %.6g %.6g %.6g\n",
           cycles, replies, bad, late, missing, flagged, u[0], u[1], u[2]);
    return replies == cycles && bad == 0 && late == 0 && flagged == 0 ? 0 : 1;
}
