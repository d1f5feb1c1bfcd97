/* libFuzzer target: the runtime's datagram handler rt_server_handle (sessions, sequence window, ranges,
 * plausibility, stale requests, the optional key, the CSV record and statistics formatting), on a fresh
 * server per input. Properties: no crash/UB (ASan, UBSan); every reply unpacks (and its tag checks),
 * echoes the request's session and seq, and carries a finite control inside the hardware bounds; the
 * counters add up (rx = accepted + dropped, replies = accepted).
 *
 * Input: byte 0 = options (bit 0 pin the ECU port, bit 1 shared key, bit 2 RTI mode, bits 3-4 payload
 * policy, bits 5-7 session timeout); then records until the input ends:
 *   kind (bit 0: 0 raw, 1 built; bits 1-2 source: ECU, ECU address other port, foreign, none), age in ms,
 *   raw:   length (1 byte) and that many bytes;
 *   built: session index (2 bits), seq step (int8), flags (low 3 bits, bit 3 f32, bit 4 untagged,
 *          bit 5 flip one byte), then one byte per real picking a value from a table (missing bytes: 0). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <arpa/inet.h>
#include <netinet/in.h>

#include "nmpc_proto.h"
#include "rt_key.h"
#include "rt_server.h"

#define MAX_RECORDS 48
#define MAXV 512

static char key_path[64];
static rt_key key;
static int have_key_file;

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    static const char hex[] = "00112233445566778899aabbccddeeff0123456789abcdef0123456789abcdef\n";
    FILE *f;
    char err[256];
    (void)argc;
    (void)argv;
    snprintf(key_path, sizeof key_path, "/tmp/fuzz_server_%ld.key", (long)getpid());
    f = fopen(key_path, "w");
    if (f) {
        fputs(hex, f);
        fclose(f);
        chmod(key_path, 0600);
        have_key_file = rt_key_supported() && rt_key_load(&key, key_path, err, sizeof err) == 0;
    }
    return 0;
}

static double pick(uint8_t b, double lo, double hi)
{
    static const double table[16] = {0.0, 1.0, -1.0, 3.0, 6.0, 100.0, 1e-300, -1e-6, 1e6, 1e7, 0.5, 210.0,
                                     2.5, 15.0, 360.0, 150.0};
    if (b < 16)
        return table[b];
    if (b == 16)
        return NAN;
    if (b == 17)
        return INFINITY;
    return lo + (hi - lo) * (double)(b - 18) / 237.0; /* spread over a plausible interval */
}

static void check(int ok)
{
    if (!ok)
        abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    rt_options o;
    rt_server *s;
    char err[512], line[4096];
    const nmpc_layout *L;
    uint32_t seq[4] = {0, 100, 0xFFFFFF00u, 7};
    const uint32_t sessions[4] = {1, 2, 0xDEADBEEFu, 0};
    double ulo[64], uhi[64], ylo[64], yhi[64];
    size_t pos = 1;
    int records = 0, keyed;
    struct sockaddr_in ecu, other_port, foreign;
    if (size < 1)
        return 0;
    rt_options_defaults(&o);
    strcpy(o.ecu_addr, "10.0.0.1");
    o.ecu_port = (data[0] & 1) ? 4000 : -1;
    keyed = (data[0] & 2) && have_key_file;
    if (keyed)
        snprintf(o.key_path, sizeof o.key_path, "%s", key_path);
    o.mode = (data[0] & 4) ? RT_MODE_RTI : RT_MODE_SQP;
    o.payload = ((data[0] >> 3) & 3) == 1 ? RT_PAYLOAD_F64 : ((data[0] >> 3) & 3) == 2 ? RT_PAYLOAD_F32
                                                                                         : RT_PAYLOAD_AUTO;
    o.session_timeout_ms = 1.0 + 40.0 * (double)(data[0] >> 5);
    o.deadline_ms = 20.0;
    s = rt_server_create(&o, err, sizeof err);
    check(s != NULL);
    L = rt_server_layout(s);
    check((size_t)L->nu <= 64 && (size_t)L->ny <= 64);
    rt_server_input_bounds(s, ulo, uhi);
    rt_server_output_limits(s, ylo, yhi);
    memset(&ecu, 0, sizeof ecu);
    ecu.sin_family = AF_INET;
    ecu.sin_port = htons(4000);
    inet_pton(AF_INET, "10.0.0.1", &ecu.sin_addr);
    other_port = ecu;
    other_port.sin_port = htons(4001);
    foreign = ecu;
    inet_pton(AF_INET, "10.0.0.2", &foreign.sin_addr);

    while (pos + 2 <= size && records++ < MAX_RECORDS) {
        const uint8_t kind = data[pos], age = data[pos + 1];
        uint8_t buf[NMPC_PROTO_MAX_DATAGRAM + NMPC_PROTO_TAG_SIZE], out[NMPC_PROTO_MAX_DATAGRAM];
        size_t len = 0, n;
        const struct sockaddr_in *src = (kind >> 1 & 3) == 0 ? &ecu : (kind >> 1 & 3) == 1 ? &other_port : &foreign;
        nmpc_header h;
        rt_cycle_record rec;
        pos += 2;
        memset(&h, 0, sizeof h);
        if ((kind & 1) == 0) { /* raw */
            if (pos >= size)
                break;
            len = data[pos++];
            if (len > size - pos)
                len = size - pos;
            memcpy(buf, data + pos, len);
            pos += len;
        } else { /* built: a valid datagram of a chosen session, seq, flags and values */
            double v[MAXV];
            size_t nr, i;
            unsigned sel, fl;
            int8_t step;
            if (pos + 3 > size)
                break;
            sel = data[pos] & 3u;
            step = (int8_t)data[pos + 1];
            fl = data[pos + 2];
            pos += 3;
            seq[sel] += (uint32_t)(int32_t)step;
            h.session = sessions[sel];
            h.seq = seq[sel];
            h.cycle = h.seq;
            h.flags = (uint16_t)(fl & 7u);
            h.format = (fl & 8u) ? NMPC_FMT_F32 : NMPC_FMT_F64;
            nr = (size_t)L->ny + L->nu + (size_t)L->n_ref * L->ny;
            check(nr <= MAXV);
            for (i = 0; i < nr; ++i) {
                const uint8_t b = pos < size ? data[pos++] : 0;
                double lo, hi;
                if (i < L->ny) {
                    lo = ylo[i];
                    hi = yhi[i];
                } else if (i < (size_t)L->ny + L->nu) {
                    lo = ulo[i - L->ny];
                    hi = uhi[i - L->ny];
                } else {
                    lo = ylo[(i - L->ny - L->nu) % L->ny];
                    hi = yhi[(i - L->ny - L->nu) % L->ny];
                }
                v[i] = pick(b, lo, hi);
            }
            len = nmpc_pack_request(L, &h, v, v + L->ny, v + L->ny + L->nu, buf, sizeof buf);
            check(len > 0);
            if (keyed && !(fl & 16u))
                len = nmpc_tag_append(buf, len, sizeof buf, rt_key_mac, &key);
            if ((fl & 32u) && len > 0 && pos < size)
                buf[data[pos++] % len] ^= 0x5A;
        }
        if ((kind >> 1 & 3) == 3)
            n = rt_server_handle(s, buf, len, NULL, 0, rt_now() - 1e-3 * age, out, sizeof out, &rec);
        else
            n = rt_server_handle(s, buf, len, (const struct sockaddr *)src, sizeof *src, rt_now() - 1e-3 * age,
                                 out, sizeof out, &rec);
        if (n > 0) {
            nmpc_header rh;
            nmpc_reply_stats st;
            double u[64];
            size_t body = n;
            int j;
            check(rec.accepted);
            if (keyed)
                body = nmpc_tag_check(out, n, rt_key_mac, &key);
            check(body > 0 && nmpc_unpack_reply(L, out, body, &rh, u, &st) == NMPC_OK);
            check(rh.session == rec.session && rh.seq == rec.seq);
            for (j = 0; j < L->nu; ++j)
                check(isfinite(u[j]) && u[j] >= ulo[j] && u[j] <= uhi[j]);
        } else {
            check(!rec.accepted);
        }
        rt_server_format_record(&rec, line, sizeof line);
        {
            const rt_counters *c = rt_server_counters(s);
            check(c->rx == c->accepted + c->dropped && c->replies == c->accepted);
        }
    }
    rt_server_format_stats(s, line, sizeof line);
    rt_server_destroy(s);
    return 0;
}
