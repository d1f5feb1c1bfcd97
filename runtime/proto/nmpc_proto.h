/* nmpc_proto.h - the UDP protocol between an ECU and the nmpcgen runtime (docs/protocol.md).
 *
 * Plain C99, no POSIX, no heap, no static mutable data: an ECU side (dSPACE MicroAutoBox, any C99
 * target) compiles nmpc_proto.c as it is. Every multi-byte field is little-endian on the wire whatever
 * the host's byte order; reals are IEEE 754 binary64 (default) or binary32.
 *
 * Datagram = 32-byte header | payload | CRC32 (IEEE 802.3, over header and payload) [| 16-byte tag].
 * The tag (a MAC of everything before it) is present when both sides share a key; the MAC itself is
 * the caller's (nmpc_mac_fn), so that this library needs no crypto code of its own.
 * Sizes depend on the network (its NY outputs, NU inputs, N horizon) and are given by an nmpc_layout,
 * which both sides fill from the generated header (<name>_solver.h) or their own configuration.
 */
#ifndef NMPC_PROTO_H
#define NMPC_PROTO_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define NMPC_PROTO_MAGIC 0x43504D4Eu /* bytes 'N' 'M' 'P' 'C' on the wire */
#define NMPC_PROTO_VERSION 1u
#define NMPC_PROTO_HEADER_SIZE 32u
#define NMPC_PROTO_CRC_SIZE 4u
#define NMPC_PROTO_MAX_DATAGRAM 1472u /* one Ethernet frame without fragmentation */
#define NMPC_PROTO_REPLY_STATS_SIZE 20u
#define NMPC_PROTO_TAG_SIZE 16u /* MAC tag appended with a shared key (HMAC-SHA-256 truncated to 128 bits) */

/* message types */
#define NMPC_MSG_REQUEST 1u /* ECU -> runtime */
#define NMPC_MSG_REPLY 2u   /* runtime -> ECU */

/* payload formats */
#define NMPC_FMT_F64 0u
#define NMPC_FMT_F32 1u

/* request flags */
#define NMPC_REQ_ENABLE 0x0001u  /* apply the NMPC: solve and return a control */
#define NMPC_REQ_RESTART 0x0002u /* first packet of a new ECU session (ECU restart): sequence restarts */
#define NMPC_REQ_RESET 0x0004u   /* reset the controller (observer and solver) before this cycle */
#define NMPC_REQ_KNOWN (NMPC_REQ_ENABLE | NMPC_REQ_RESTART | NMPC_REQ_RESET)

/* reply flags */
#define NMPC_REP_FALLBACK 0x0001u    /* the control is the safe fallback (shifted previous plan, clamped) */
#define NMPC_REP_DEADLINE 0x0002u    /* the solve missed the deadline */
#define NMPC_REP_SOLVER_FAIL 0x0004u /* the solver returned a failure status */
#define NMPC_REP_DISABLED 0x0008u    /* ENABLE was clear: observer updated, control = applied input */
#define NMPC_REP_RESTARTED 0x0010u   /* the controller was reset in this cycle (restart or reset flag) */
#define NMPC_REP_BUSY 0x0020u        /* a late solve was still running: no new solve was started */
#define NMPC_REP_STALE 0x0040u       /* the request waited in the runtime's queue past its deadline: no solve */

/* Results of the unpack functions. "Its message" is the size nmpc_request_size / nmpc_reply_size give
 * for the datagram's type and format. The checks run in this order: short (below header + CRC), magic,
 * version, format (type, payload format, reserved byte), short / long (against its message), length,
 * crc, hash, format (unknown request flag), nonfinite. */
enum nmpc_proto_result {
    NMPC_OK = 0,
    NMPC_E_SHORT,     /* datagram shorter than the header + CRC or than its message */
    NMPC_E_MAGIC,     /* wrong magic */
    NMPC_E_VERSION,   /* unsupported protocol version */
    NMPC_E_FORMAT,    /* unknown type or payload format, a reserved field set, or an unknown request flag */
    NMPC_E_LONG,      /* datagram longer than its message */
    NMPC_E_LENGTH,    /* payload length field disagrees with the layout */
    NMPC_E_CRC,       /* CRC mismatch */
    NMPC_E_HASH,      /* built for another network (spec hash differs) */
    NMPC_E_NONFINITE, /* a NaN or an infinity in the payload */
    NMPC_E_ARG,       /* bad arguments (NULL, buffer too small, layout too large) */
    NMPC_E_COUNT
};

/* Sizes of one network. n_ref: reference stages per request (the runtime uses N + 1: stages 0..N). */
typedef struct {
    uint16_t ny, nu, n_ref;
    uint64_t spec_hash;
} nmpc_layout;

/* The header fields a caller sets or reads (magic, version, payload length and CRC are implicit). */
typedef struct {
    uint8_t type;   /* NMPC_MSG_* */
    uint8_t format; /* NMPC_FMT_* */
    uint64_t spec_hash;
    uint32_t session; /* ECU session id, new at every ECU start */
    uint32_t seq;     /* sequence number, strictly increasing within a session; a reply echoes it */
    uint32_t cycle;   /* engine cycle counter of the ECU; a reply echoes it */
    uint16_t flags;   /* NMPC_REQ_* or NMPC_REP_* */
} nmpc_header;

/* Request payload, in this order: y_meas[ny], u_applied[nu], y_ref[n_ref][ny] (stage-major). */
typedef struct {
    double *y_meas;    /* measured outputs of the cycle that just ended */
    double *u_applied; /* inputs the ECU actually applied in that cycle */
    double *y_ref;     /* n_ref * ny references, stage 0 first */
} nmpc_request_data;

/* Reply payload: u[nu] reals, then the statistics block (fixed 20 bytes). */
typedef struct {
    int16_t solver_status;   /* the generated solver's status code; -1: no solve in this cycle */
    uint16_t sqp_iterations; /* saturated at 65535 */
    uint16_t qp_iterations;  /* summed over the SQP iterations, saturated */
    uint32_t solve_time_us;  /* solver time of this cycle */
    uint32_t turnaround_us;  /* reception of the request to the reply being sent */
    uint32_t dropped_total;  /* datagrams the runtime dropped so far */
} nmpc_reply_stats;

/* Datagram sizes of a layout and format (0 if the format is unknown). */
size_t nmpc_request_size(const nmpc_layout *l, unsigned format);
size_t nmpc_reply_size(const nmpc_layout *l, unsigned format);

/* CRC-32/IEEE (reflected 0xEDB88320, init and final xor 0xFFFFFFFF); crc32("123456789") = 0xCBF43926. */
uint32_t nmpc_crc32(const uint8_t *data, size_t len);

/* Pack: h->type is set by the function, h->spec_hash is taken from the layout. Returns the datagram
 * length, 0 on bad arguments (cap too small, NULL arrays, unknown format). Values are written as given
 * (non-finite values are packed; the receiver drops them). */
size_t nmpc_pack_request(const nmpc_layout *l, const nmpc_header *h, const double *y_meas,
                         const double *u_applied, const double *y_ref, uint8_t *buf, size_t cap);
size_t nmpc_pack_reply(const nmpc_layout *l, const nmpc_header *h, const double *u,
                       const nmpc_reply_stats *st, uint8_t *buf, size_t cap);

/* Unpack and check, in the order of enum nmpc_proto_result; returns NMPC_OK or the first failed check.
 * The output arrays
 * are written only when the result is NMPC_OK (so a bad datagram never changes the caller's data). */
int nmpc_unpack_request(const nmpc_layout *l, const uint8_t *buf, size_t len, nmpc_header *h,
                        double *y_meas, double *u_applied, double *y_ref);
int nmpc_unpack_reply(const nmpc_layout *l, const uint8_t *buf, size_t len, nmpc_header *h, double *u,
                      nmpc_reply_stats *st);

/* Peek at the header of any datagram with a valid magic/version/length/CRC (for diagnostics). */
int nmpc_peek_header(const uint8_t *buf, size_t len, nmpc_header *h);

/* "0123456789abcdef" -> 0x0123456789abcdef; returns 0 on success, -1 if not exactly 16 hex digits. */
int nmpc_parse_hash(const char *hex, uint64_t *value);

/* Name of a result code, e.g. "crc". */
const char *nmpc_proto_result_name(int result);

/* ---- shared key (optional) ----
 * mac(ctx, data, len, tag) writes the NMPC_PROTO_TAG_SIZE-byte tag of data; both sides use the same
 * function and key (the runtime: HMAC-SHA-256 truncated to 16 bytes, docs/protocol.md). */
typedef void (*nmpc_mac_fn)(void *ctx, const uint8_t *data, size_t len, uint8_t *tag);

/* Appends the tag of buf[0..len) at buf + len. Returns len + NMPC_PROTO_TAG_SIZE, 0 if cap is too small
 * or an argument is NULL. */
size_t nmpc_tag_append(uint8_t *buf, size_t len, size_t cap, nmpc_mac_fn mac, void *ctx);
/* Checks the tag at the end of buf[0..len) in constant time. Returns the length without the tag
 * (len - NMPC_PROTO_TAG_SIZE) when it is valid, 0 otherwise. */
size_t nmpc_tag_check(const uint8_t *buf, size_t len, nmpc_mac_fn mac, void *ctx);

/* ---- ECU side: session, sequence and recovery (no clock, no heap) ----
 * The ECU calls nmpc_ecu_request() for every request it sends, nmpc_ecu_reply() for every valid reply it
 * receives, and nmpc_ecu_cycle_end() once per cycle. A session is dead after dead_after consecutive
 * requests without a matching reply (the runtime refuses it, or it restarted and lost it, or the link is
 * down): nmpc_ecu_cycle_end() then returns 1 and the ECU starts a new one with nmpc_ecu_renew() and a
 * new random session id. The same happens before seq would wrap. */
typedef struct {
    uint32_t session, next_seq;
    uint32_t out_seq;         /* seq of the outstanding request */
    unsigned outstanding;     /* a request of this cycle awaits its reply */
    unsigned answered;        /* the outstanding request was answered */
    unsigned restart_pending; /* RESTART is set until the first reply of the session */
    unsigned missed;          /* consecutive requests without a matching reply */
    unsigned dead_after;      /* >= 1 */
    unsigned long renewals;   /* sessions started by nmpc_ecu_renew */
} nmpc_ecu;

void nmpc_ecu_init(nmpc_ecu *e, uint32_t session, unsigned dead_after);
/* Fills session and seq of h and ORs RESTART into h->flags while the session is new. */
void nmpc_ecu_request(nmpc_ecu *e, nmpc_header *h);
/* Returns 1 if the reply answers the outstanding request (session and seq match), else 0. */
int nmpc_ecu_reply(nmpc_ecu *e, const nmpc_header *reply);
/* Ends a cycle; returns 1 if the session is dead and must be renewed. */
int nmpc_ecu_cycle_end(nmpc_ecu *e);
/* Starts a new session (sequence from 0, RESTART until the first reply). session must differ from the
 * current one. */
void nmpc_ecu_renew(nmpc_ecu *e, uint32_t session);

#ifdef __cplusplus
}
#endif

#endif /* NMPC_PROTO_H */
