/* nmpc_proto.c - packing, unpacking and checks of the nmpcgen UDP protocol (docs/protocol.md). C99. */
#include "nmpc_proto.h"

#include <math.h>
#include <string.h>

/* ---- little-endian primitives ---- */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

static void put_u64(uint8_t *p, uint64_t v)
{
    put_u32(p, (uint32_t)(v & 0xFFFFFFFFu));
    put_u32(p + 4, (uint32_t)(v >> 32));
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t get_u64(const uint8_t *p) { return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32); }

static void put_real(uint8_t *p, unsigned format, double v)
{
    if (format == NMPC_FMT_F32) {
        float f = (float)v;
        uint32_t b;
        memcpy(&b, &f, sizeof b);
        put_u32(p, b);
    } else {
        uint64_t b;
        memcpy(&b, &v, sizeof b);
        put_u64(p, b);
    }
}

static double get_real(const uint8_t *p, unsigned format)
{
    if (format == NMPC_FMT_F32) {
        uint32_t b = get_u32(p);
        float f;
        memcpy(&f, &b, sizeof f);
        return (double)f;
    } else {
        uint64_t b = get_u64(p);
        double d;
        memcpy(&d, &b, sizeof d);
        return d;
    }
}

static size_t real_size(unsigned format)
{
    return format == NMPC_FMT_F64 ? 8u : format == NMPC_FMT_F32 ? 4u : 0u;
}

/* ---- CRC-32/IEEE, nibble table ---- */

uint32_t nmpc_crc32(const uint8_t *data, size_t len)
{
    static const uint32_t t[16] = {0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu,
                                   0x76DC4190u, 0x6B6B51F4u, 0x4DB26158u, 0x5005713Cu,
                                   0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
                                   0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu};
    uint32_t c = 0xFFFFFFFFu;
    size_t i;
    for (i = 0; i < len; ++i) {
        c ^= data[i];
        c = (c >> 4) ^ t[c & 0x0Fu];
        c = (c >> 4) ^ t[c & 0x0Fu];
    }
    return c ^ 0xFFFFFFFFu;
}

/* ---- sizes ---- */

static size_t request_reals(const nmpc_layout *l)
{
    return (size_t)l->ny + (size_t)l->nu + (size_t)l->n_ref * (size_t)l->ny;
}

size_t nmpc_request_size(const nmpc_layout *l, unsigned format)
{
    size_t rs = real_size(format);
    if (!l || rs == 0)
        return 0;
    return NMPC_PROTO_HEADER_SIZE + request_reals(l) * rs + NMPC_PROTO_CRC_SIZE;
}

size_t nmpc_reply_size(const nmpc_layout *l, unsigned format)
{
    size_t rs = real_size(format);
    if (!l || rs == 0)
        return 0;
    return NMPC_PROTO_HEADER_SIZE + (size_t)l->nu * rs + NMPC_PROTO_REPLY_STATS_SIZE + NMPC_PROTO_CRC_SIZE;
}

/* ---- header ---- */

static void put_header(uint8_t *buf, const nmpc_header *h, unsigned type, uint64_t hash, size_t payload)
{
    put_u32(buf + 0, NMPC_PROTO_MAGIC);
    buf[4] = (uint8_t)NMPC_PROTO_VERSION;
    buf[5] = (uint8_t)type;
    buf[6] = h->format;
    buf[7] = 0;
    put_u64(buf + 8, hash);
    put_u32(buf + 16, h->session);
    put_u32(buf + 20, h->seq);
    put_u32(buf + 24, h->cycle);
    put_u16(buf + 28, h->flags);
    put_u16(buf + 30, (uint16_t)payload);
}

static void get_header(const uint8_t *buf, nmpc_header *h)
{
    h->type = buf[5];
    h->format = buf[6];
    h->spec_hash = get_u64(buf + 8);
    h->session = get_u32(buf + 16);
    h->seq = get_u32(buf + 20);
    h->cycle = get_u32(buf + 24);
    h->flags = get_u16(buf + 28);
}

static void put_crc(uint8_t *buf, size_t body)
{
    put_u32(buf + body, nmpc_crc32(buf, body));
}

/* Checks shared by requests and replies, up to and including the spec hash. */
static int check_datagram(const nmpc_layout *l, const uint8_t *buf, size_t len, unsigned type,
                          nmpc_header *h)
{
    size_t expected;
    unsigned format;
    if (!buf || len < NMPC_PROTO_HEADER_SIZE + NMPC_PROTO_CRC_SIZE)
        return NMPC_E_SHORT;
    if (get_u32(buf) != NMPC_PROTO_MAGIC)
        return NMPC_E_MAGIC;
    if (buf[4] != NMPC_PROTO_VERSION)
        return NMPC_E_VERSION;
    format = buf[6];
    if (buf[5] != type || real_size(format) == 0 || buf[7] != 0)
        return NMPC_E_FORMAT;
    expected = type == NMPC_MSG_REQUEST ? nmpc_request_size(l, format) : nmpc_reply_size(l, format);
    if (len < expected)
        return NMPC_E_SHORT;
    if (len > expected)
        return NMPC_E_LONG;
    if ((size_t)get_u16(buf + 30) != expected - NMPC_PROTO_HEADER_SIZE - NMPC_PROTO_CRC_SIZE)
        return NMPC_E_LENGTH;
    if (get_u32(buf + len - NMPC_PROTO_CRC_SIZE) != nmpc_crc32(buf, len - NMPC_PROTO_CRC_SIZE))
        return NMPC_E_CRC;
    get_header(buf, h);
    if (h->spec_hash != l->spec_hash)
        return NMPC_E_HASH;
    if (type == NMPC_MSG_REQUEST && (h->flags & ~NMPC_REQ_KNOWN) != 0)
        return NMPC_E_FORMAT;
    return NMPC_OK;
}

static int layout_ok(const nmpc_layout *l)
{
    return l && l->ny > 0 && l->nu > 0 && nmpc_request_size(l, NMPC_FMT_F64) <= NMPC_PROTO_MAX_DATAGRAM &&
           nmpc_reply_size(l, NMPC_FMT_F64) <= NMPC_PROTO_MAX_DATAGRAM;
}

/* ---- requests ---- */

size_t nmpc_pack_request(const nmpc_layout *l, const nmpc_header *h, const double *y_meas,
                         const double *u_applied, const double *y_ref, uint8_t *buf, size_t cap)
{
    size_t size, rs, off, i, nref;
    if (!layout_ok(l) || !h || !y_meas || !u_applied || !y_ref || !buf)
        return 0;
    rs = real_size(h->format);
    size = nmpc_request_size(l, h->format);
    if (rs == 0 || cap < size)
        return 0;
    put_header(buf, h, NMPC_MSG_REQUEST, l->spec_hash, size - NMPC_PROTO_HEADER_SIZE - NMPC_PROTO_CRC_SIZE);
    off = NMPC_PROTO_HEADER_SIZE;
    for (i = 0; i < l->ny; ++i, off += rs)
        put_real(buf + off, h->format, y_meas[i]);
    for (i = 0; i < l->nu; ++i, off += rs)
        put_real(buf + off, h->format, u_applied[i]);
    nref = (size_t)l->n_ref * l->ny;
    for (i = 0; i < nref; ++i, off += rs)
        put_real(buf + off, h->format, y_ref[i]);
    put_crc(buf, off);
    return size;
}

int nmpc_unpack_request(const nmpc_layout *l, const uint8_t *buf, size_t len, nmpc_header *h,
                        double *y_meas, double *u_applied, double *y_ref)
{
    nmpc_header tmp;
    size_t rs, off, i, n;
    int r;
    if (!layout_ok(l) || !h || !y_meas || !u_applied || !y_ref)
        return NMPC_E_ARG;
    r = check_datagram(l, buf, len, NMPC_MSG_REQUEST, &tmp);
    if (r != NMPC_OK)
        return r;
    rs = real_size(tmp.format);
    n = request_reals(l);
    for (i = 0, off = NMPC_PROTO_HEADER_SIZE; i < n; ++i, off += rs)
        if (!isfinite(get_real(buf + off, tmp.format)))
            return NMPC_E_NONFINITE;
    off = NMPC_PROTO_HEADER_SIZE;
    for (i = 0; i < l->ny; ++i, off += rs)
        y_meas[i] = get_real(buf + off, tmp.format);
    for (i = 0; i < l->nu; ++i, off += rs)
        u_applied[i] = get_real(buf + off, tmp.format);
    n = (size_t)l->n_ref * l->ny;
    for (i = 0; i < n; ++i, off += rs)
        y_ref[i] = get_real(buf + off, tmp.format);
    *h = tmp;
    return NMPC_OK;
}

/* ---- replies ---- */

size_t nmpc_pack_reply(const nmpc_layout *l, const nmpc_header *h, const double *u,
                       const nmpc_reply_stats *st, uint8_t *buf, size_t cap)
{
    size_t size, rs, off, i;
    if (!layout_ok(l) || !h || !u || !st || !buf)
        return 0;
    rs = real_size(h->format);
    size = nmpc_reply_size(l, h->format);
    if (rs == 0 || cap < size)
        return 0;
    put_header(buf, h, NMPC_MSG_REPLY, l->spec_hash, size - NMPC_PROTO_HEADER_SIZE - NMPC_PROTO_CRC_SIZE);
    off = NMPC_PROTO_HEADER_SIZE;
    for (i = 0; i < l->nu; ++i, off += rs)
        put_real(buf + off, h->format, u[i]);
    put_u16(buf + off, (uint16_t)st->solver_status);
    put_u16(buf + off + 2, st->sqp_iterations);
    put_u16(buf + off + 4, st->qp_iterations);
    put_u16(buf + off + 6, 0);
    put_u32(buf + off + 8, st->solve_time_us);
    put_u32(buf + off + 12, st->turnaround_us);
    put_u32(buf + off + 16, st->dropped_total);
    off += NMPC_PROTO_REPLY_STATS_SIZE;
    put_crc(buf, off);
    return size;
}

int nmpc_unpack_reply(const nmpc_layout *l, const uint8_t *buf, size_t len, nmpc_header *h, double *u,
                      nmpc_reply_stats *st)
{
    nmpc_header tmp;
    size_t rs, off, i;
    int r;
    if (!layout_ok(l) || !h || !u || !st)
        return NMPC_E_ARG;
    r = check_datagram(l, buf, len, NMPC_MSG_REPLY, &tmp);
    if (r != NMPC_OK)
        return r;
    rs = real_size(tmp.format);
    for (i = 0, off = NMPC_PROTO_HEADER_SIZE; i < l->nu; ++i, off += rs)
        if (!isfinite(get_real(buf + off, tmp.format)))
            return NMPC_E_NONFINITE;
    for (i = 0, off = NMPC_PROTO_HEADER_SIZE; i < l->nu; ++i, off += rs)
        u[i] = get_real(buf + off, tmp.format);
    st->solver_status = (int16_t)get_u16(buf + off);
    st->sqp_iterations = get_u16(buf + off + 2);
    st->qp_iterations = get_u16(buf + off + 4);
    st->solve_time_us = get_u32(buf + off + 8);
    st->turnaround_us = get_u32(buf + off + 12);
    st->dropped_total = get_u32(buf + off + 16);
    *h = tmp;
    return NMPC_OK;
}

int nmpc_peek_header(const uint8_t *buf, size_t len, nmpc_header *h)
{
    size_t payload;
    if (!buf || !h || len < NMPC_PROTO_HEADER_SIZE + NMPC_PROTO_CRC_SIZE)
        return NMPC_E_SHORT;
    if (get_u32(buf) != NMPC_PROTO_MAGIC)
        return NMPC_E_MAGIC;
    if (buf[4] != NMPC_PROTO_VERSION)
        return NMPC_E_VERSION;
    payload = get_u16(buf + 30);
    if (len != NMPC_PROTO_HEADER_SIZE + payload + NMPC_PROTO_CRC_SIZE)
        return NMPC_E_LENGTH;
    if (get_u32(buf + len - NMPC_PROTO_CRC_SIZE) != nmpc_crc32(buf, len - NMPC_PROTO_CRC_SIZE))
        return NMPC_E_CRC;
    get_header(buf, h);
    return NMPC_OK;
}

int nmpc_parse_hash(const char *hex, uint64_t *value)
{
    uint64_t v = 0;
    int i;
    if (!hex || !value)
        return -1;
    for (i = 0; i < 16; ++i) {
        const char c = hex[i];
        unsigned d;
        if (c >= '0' && c <= '9')
            d = (unsigned)(c - '0');
        else if (c >= 'a' && c <= 'f')
            d = (unsigned)(c - 'a' + 10);
        else if (c >= 'A' && c <= 'F')
            d = (unsigned)(c - 'A' + 10);
        else
            return -1;
        v = (v << 4) | d;
    }
    if (hex[16] != '\0')
        return -1;
    *value = v;
    return 0;
}

const char *nmpc_proto_result_name(int result)
{
    static const char *const names[NMPC_E_COUNT] = {"ok",  "short", "magic", "version",   "format", "long",
                                                    "length", "crc", "hash", "nonfinite", "arg"};
    return result >= 0 && result < NMPC_E_COUNT ? names[result] : "unknown";
}

/* ---- shared key ---- */

size_t nmpc_tag_append(uint8_t *buf, size_t len, size_t cap, nmpc_mac_fn mac, void *ctx)
{
    if (!buf || !mac || len > cap || cap - len < NMPC_PROTO_TAG_SIZE)
        return 0;
    mac(ctx, buf, len, buf + len);
    return len + NMPC_PROTO_TAG_SIZE;
}

size_t nmpc_tag_check(const uint8_t *buf, size_t len, nmpc_mac_fn mac, void *ctx)
{
    uint8_t tag[NMPC_PROTO_TAG_SIZE];
    unsigned diff = 0;
    size_t i, body;
    if (!buf || !mac || len < NMPC_PROTO_TAG_SIZE)
        return 0;
    body = len - NMPC_PROTO_TAG_SIZE;
    mac(ctx, buf, body, tag);
    for (i = 0; i < NMPC_PROTO_TAG_SIZE; ++i) /* no early exit: the time does not depend on the tag */
        diff |= (unsigned)(tag[i] ^ buf[body + i]);
    return diff == 0 ? body : 0;
}

/* ---- ECU side ---- */

void nmpc_ecu_init(nmpc_ecu *e, uint32_t session, unsigned dead_after)
{
    memset(e, 0, sizeof *e);
    e->dead_after = dead_after ? dead_after : 1u;
    e->session = session;
    e->restart_pending = 1;
}

void nmpc_ecu_request(nmpc_ecu *e, nmpc_header *h)
{
    h->session = e->session;
    h->seq = e->next_seq++;
    if (e->restart_pending)
        h->flags = (uint16_t)(h->flags | NMPC_REQ_RESTART);
    e->out_seq = h->seq;
    e->outstanding = 1;
    e->answered = 0;
}

int nmpc_ecu_reply(nmpc_ecu *e, const nmpc_header *reply)
{
    if (!e->outstanding || e->answered || reply->session != e->session || reply->seq != e->out_seq)
        return 0;
    e->answered = 1;
    e->restart_pending = 0;
    e->missed = 0;
    return 1;
}

int nmpc_ecu_cycle_end(nmpc_ecu *e)
{
    if (e->outstanding && !e->answered)
        e->missed++;
    e->outstanding = 0;
    return e->missed >= e->dead_after || e->next_seq == 0xFFFFFFFFu;
}

void nmpc_ecu_renew(nmpc_ecu *e, uint32_t session)
{
    const unsigned dead_after = e->dead_after;
    const unsigned long renewals = e->renewals + 1;
    nmpc_ecu_init(e, session, dead_after);
    e->renewals = renewals;
}
