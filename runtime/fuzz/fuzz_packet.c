/* libFuzzer target: the protocol parser. Byte 0 of the input picks a layout, the rest is the datagram.
 * Properties: no crash/UB (ASan, UBSan); an accepted datagram re-packs to the same bytes; a rejected one
 * leaves the output arrays untouched. */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "nmpc_proto.h"
#ifdef RT_HAVE_BINDING
#include "nmpc_binding.h"
#endif

#define MAXR 256

/* layouts[0] is the runtime's network when the binding is given (sizes and spec hash of the generated
 * solver, set in LLVMFuzzerInitialize), else HCCI's sizes with an arbitrary hash */
static nmpc_layout layouts[4] = {
    {4, 3, 4, 0x0123456789abcdefull},
    {1, 1, 1, 0x0123456789abcdefull},
    {8, 4, 11, 0xfedcba9876543210ull},
    {2, 2, 30, 0x0ull},
};

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
#ifdef RT_HAVE_BINDING
    layouts[0].ny = NMPC_UP(NY);
    layouts[0].nu = NMPC_UP(NU);
    layouts[0].n_ref = NMPC_UP(N) + 1;
    if (nmpc_parse_hash(NMPC_UP(SPEC_HASH), &layouts[0].spec_hash) != 0)
        abort();
#endif
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    nmpc_header h;
    nmpc_reply_stats st;
    const nmpc_layout *l;
    double y[MAXR], u[MAXR], r[MAXR], y2[MAXR], u2[MAXR], r2[MAXR];
    uint8_t out[NMPC_PROTO_MAX_DATAGRAM];
    const uint8_t *buf;
    size_t len, i;
    int res;
    if (size < 1)
        return 0;
    l = &layouts[data[0] & 3u];
    buf = data + 1;
    len = size - 1;
    for (i = 0; i < MAXR; ++i)
        y[i] = u[i] = r[i] = 12345.0;
    res = nmpc_unpack_request(l, buf, len, &h, y, u, r);
    if (res != NMPC_OK) {
        for (i = 0; i < MAXR; ++i)
            if (y[i] != 12345.0 || u[i] != 12345.0 || r[i] != 12345.0)
                abort();
    } else {
        size_t n = nmpc_pack_request(l, &h, y, u, r, out, sizeof out);
        if (n != len || memcmp(out, buf, len) != 0)
            abort();
        if (nmpc_unpack_request(l, out, n, &h, y2, u2, r2) != NMPC_OK)
            abort();
    }
    res = nmpc_unpack_reply(l, buf, len, &h, u, &st);
    if (res == NMPC_OK) {
        size_t n = nmpc_pack_reply(l, &h, u, &st, out, sizeof out);
        if (n != len)
            abort();
    }
    (void)nmpc_peek_header(buf, len, &h);
    (void)nmpc_proto_result_name(res);
    return 0;
}
