/* rt_key.h - the optional shared key of the runtime and the ECU simulator: a key file and the MAC of
 * docs/protocol.md (HMAC-SHA-256 truncated to NMPC_PROTO_TAG_SIZE bytes, GNU Nettle's implementation). */
#ifndef RT_KEY_H
#define RT_KEY_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define RT_KEY_MIN 16 /* bytes */
#define RT_KEY_MAX 64

typedef struct {
    uint8_t bytes[RT_KEY_MAX];
    size_t len;
    union { /* the MAC's state after the key (Nettle's struct hmac_sha256_ctx), set by rt_key_set */
        uint64_t align;
        unsigned char bytes[512];
    } state;
} rt_key;

/* 1 if this build has the MAC (Nettle was found), else 0. */
int rt_key_supported(void);

/* Reads a key file: RT_KEY_MIN..RT_KEY_MAX bytes as hex digits (whitespace ignored), readable by its
 * owner only. Returns 0, or -1 with a message naming the file in err. */
int rt_key_load(rt_key *key, const char *path, char *err, size_t errlen);

/* Sets the key from len (<= RT_KEY_MAX) bytes. */
void rt_key_set(rt_key *key, const uint8_t *bytes, size_t len);

/* nmpc_mac_fn with ctx = const rt_key *: the tag of data[0..len). */
void rt_key_mac(void *ctx, const uint8_t *data, size_t len, uint8_t *tag);

#ifdef __cplusplus
}
#endif

#endif
