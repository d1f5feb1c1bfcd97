/* proto_dump.c - the protocol library's byte-order check (docs/targets.md, "PowerPC"): packs a fixed set
 * of requests and replies (binary64 and binary32 payloads, with and without a tag) with runtime/proto,
 * prints every datagram in hex, unpacks each again and prints what came back as numbers. Built for x86-64
 * and for big-endian PowerPC, the two outputs must be identical: the wire is little-endian whatever the
 * host's order. The tag's MAC is a fixed byte mix of this file (no crypto: only the framing is tested). */
#include <stdio.h>
#include <string.h>

#include "nmpc_proto.h"

#define NY 4
#define NU 3
#define NREF 4

static void mix_mac(void *ctx, const uint8_t *data, size_t len, uint8_t *tag)
{
    uint32_t h = 2166136261u ^ (uint32_t)(size_t)(ctx != NULL);
    size_t i;
    for (i = 0; i < NMPC_PROTO_TAG_SIZE; ++i)
        tag[i] = 0;
    for (i = 0; i < len; ++i) {
        h = (h ^ data[i]) * 16777619u;
        tag[i % NMPC_PROTO_TAG_SIZE] ^= (uint8_t)(h >> 24);
    }
}

static void dump(const char *what, const uint8_t *b, size_t n)
{
    size_t i;
    printf("%s %u:", what, (unsigned)n);
    for (i = 0; i < n; ++i)
        printf("%s%02x", i % 32 ? "" : "\n  ", b[i]);
    printf("\n");
}

/* a double's value as its IEEE bits, printed as a number (the same on either byte order) */
static unsigned long long bits(double x)
{
    uint64_t v;
    memcpy(&v, &x, sizeof v);
    return (unsigned long long)v;
}

static void print_values(const char *what, const double *v, int n)
{
    int i;
    printf("  %s", what);
    for (i = 0; i < n; ++i)
        printf(" %016llx", bits(v[i]));
    printf("\n");
}

int main(void)
{
    const nmpc_layout l = {NY, NU, NREF, 0x0123456789abcdefull};
    double y[NY] = {3.25, -1.0 / 3.0, 482.125, 1e-300}, u[NU] = {0.7, 5e-324, 221.5}, ref[NREF * NY];
    nmpc_reply_stats st = {-1, 65535, 12, 0x01020304u, 0xa0b0c0d0u, 7}, st2;
    nmpc_header h = {0, 0, 0, 0xdeadbeefu, 0x10203040u, 0x7fffffffu, NMPC_REQ_ENABLE | NMPC_REQ_RESTART}, h2;
    uint8_t buf[NMPC_PROTO_MAX_DATAGRAM];
    double y2[NY], u2[NU], ref2[NREF * NY];
    unsigned fmt;
    int i, failed = 0;
    for (i = 0; i < NREF * NY; ++i)
        ref[i] = (i % 2 ? -1 : 1) * (double)i * 1.5e3 + 0.125;
    printf("crc32(\"123456789\") = %08lx\n", (unsigned long)nmpc_crc32((const uint8_t *)"123456789", 9));
    for (fmt = NMPC_FMT_F64; fmt <= NMPC_FMT_F32; ++fmt) {
        size_t n, nt;
        int r;
        h.format = (uint8_t)fmt;
        n = nmpc_pack_request(&l, &h, y, u, ref, buf, sizeof buf);
        dump(fmt == NMPC_FMT_F64 ? "request f64" : "request f32", buf, n);
        r = nmpc_unpack_request(&l, buf, n, &h2, y2, u2, ref2);
        printf("  unpack: %s, session %08lx seq %08lx cycle %08lx flags %04x hash %016llx\n", nmpc_proto_result_name(r),
               (unsigned long)h2.session, (unsigned long)h2.seq, (unsigned long)h2.cycle, (unsigned)h2.flags,
               (unsigned long long)h2.spec_hash);
        failed += r != NMPC_OK;
        print_values("y", y2, NY);
        print_values("u", u2, NU);
        print_values("ref", ref2, NREF * NY);
        nt = nmpc_tag_append(buf, n, sizeof buf, mix_mac, NULL);
        dump("  tagged", buf + n, nt - n);
        failed += nmpc_tag_check(buf, nt, mix_mac, NULL) != n;
        buf[3] ^= 1u; /* one bit off: the CRC and the tag must see it */
        r = nmpc_unpack_request(&l, buf, n, &h2, y2, u2, ref2);
        printf("  corrupted: %s, tag %s\n", nmpc_proto_result_name(r), nmpc_tag_check(buf, nt, mix_mac, NULL) ? "accepted" : "rejected");

        h.flags = NMPC_REP_FALLBACK | NMPC_REP_DEADLINE;
        n = nmpc_pack_reply(&l, &h, u, &st, buf, sizeof buf);
        dump(fmt == NMPC_FMT_F64 ? "reply f64" : "reply f32", buf, n);
        r = nmpc_unpack_reply(&l, buf, n, &h2, u2, &st2);
        printf("  unpack: %s, flags %04x status %d sqp %u qp %u solve %08lx turnaround %08lx dropped %lu\n",
               nmpc_proto_result_name(r), (unsigned)h2.flags, st2.solver_status, (unsigned)st2.sqp_iterations,
               (unsigned)st2.qp_iterations, (unsigned long)st2.solve_time_us, (unsigned long)st2.turnaround_us,
               (unsigned long)st2.dropped_total);
        failed += r != NMPC_OK;
        print_values("u", u2, NU);
        h.flags = NMPC_REQ_ENABLE | NMPC_REQ_RESTART;
    }
    printf("%s\n", failed ? "FAILED" : "all unpacked");
    return failed ? 1 : 0;
}
