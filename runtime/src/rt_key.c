/* rt_key.c - key file and MAC (see rt_key.h). C99 + POSIX; the MAC is GNU Nettle's HMAC-SHA-256. */
#define _POSIX_C_SOURCE 200809L
#include "rt_key.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "nmpc_proto.h"

#ifdef RT_HAVE_NETTLE
#include <nettle/hmac.h>
typedef char rt_key_state_fits[sizeof(struct hmac_sha256_ctx) <= sizeof(((rt_key *)0)->state) ? 1 : -1];
#endif

int rt_key_supported(void)
{
#ifdef RT_HAVE_NETTLE
    return 1;
#else
    return 0;
#endif
}

static int hex_value(int c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'a' && c <= 'f')
        return c - 'a' + 10;
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1;
}

int rt_key_load(rt_key *key, const char *path, char *err, size_t n)
{
    FILE *f;
    struct stat st;
    int c, hi = -1;
    size_t digits = 0;
    memset(key, 0, sizeof *key);
    if (!rt_key_supported()) {
        snprintf(err, n, "key %s: this build has no MAC (GNU Nettle, Debian package nettle-dev, was not found)",
                 path);
        return -1;
    }
    f = fopen(path, "r");
    if (!f) {
        snprintf(err, n, "key %s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    if (fstat(fileno(f), &st) != 0 || (st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
        snprintf(err, n, "key %s: readable or writable by group or others (chmod 600 it)", path);
        fclose(f);
        return -1;
    }
    while ((c = fgetc(f)) != EOF) {
        int v;
        if (isspace(c))
            continue;
        v = hex_value(c);
        if (v < 0 || digits >= 2 * RT_KEY_MAX) {
            snprintf(err, n, "key %s: expected %d..%d hex digits, got %s", path, 2 * RT_KEY_MIN, 2 * RT_KEY_MAX,
                     v < 0 ? "another character" : "more");
            fclose(f);
            memset(key, 0, sizeof *key);
            return -1;
        }
        if (hi < 0)
            hi = v;
        else {
            key->bytes[digits / 2] = (uint8_t)(hi << 4 | v);
            hi = -1;
        }
        ++digits;
    }
    fclose(f);
    if (digits < 2 * RT_KEY_MIN || hi >= 0) {
        snprintf(err, n, "key %s: expected an even number of %d..%d hex digits, got %lu", path, 2 * RT_KEY_MIN,
                 2 * RT_KEY_MAX, (unsigned long)digits);
        memset(key, 0, sizeof *key);
        return -1;
    }
    rt_key_set(key, key->bytes, digits / 2);
    return 0;
}

void rt_key_set(rt_key *key, const uint8_t *bytes, size_t len)
{
    if (key->bytes != bytes)
        memcpy(key->bytes, bytes, len);
    key->len = len;
#ifdef RT_HAVE_NETTLE
    hmac_sha256_set_key((struct hmac_sha256_ctx *)(void *)key->state.bytes, len, key->bytes);
#endif
}

void rt_key_mac(void *ctx, const uint8_t *data, size_t len, uint8_t *tag)
{
#ifdef RT_HAVE_NETTLE
    const rt_key *key = (const rt_key *)ctx;
    struct hmac_sha256_ctx h; /* a copy of the keyed state: the key stays unchanged and shareable */
    memcpy(&h, key->state.bytes, sizeof h);
    hmac_sha256_update(&h, len, data);
    hmac_sha256_digest(&h, NMPC_PROTO_TAG_SIZE, tag);
#else
    (void)ctx;
    (void)data;
    (void)len;
    memset(tag, 0, NMPC_PROTO_TAG_SIZE);
#endif
}
