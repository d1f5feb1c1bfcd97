// The ECU-side protocol library: layout on the wire, round trips, every rejection.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <dirent.h>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "nmpc_proto.h"
#include "rt_server.h"

namespace {

const nmpc_layout kL = {4, 3, 4, 0xc8fed775f12d5006ull};

struct Req {
    double y[4] = {3.1, 6.2, 101.5, 4.25};
    double u[3] = {0.9, 0.3, 210.0};
    double r[16];
    Req() {
        for (int i = 0; i < 16; ++i) r[i] = 0.5 * i - 1.0;
    }
};

std::vector<uint8_t> pack_req(unsigned fmt, uint32_t seq = 5, uint16_t flags = NMPC_REQ_ENABLE, const Req& q = Req()) {
    nmpc_header h{};
    h.format = static_cast<uint8_t>(fmt);
    h.session = 0x11223344u;
    h.seq = seq;
    h.cycle = 77;
    h.flags = flags;
    std::vector<uint8_t> b(NMPC_PROTO_MAX_DATAGRAM);
    b.resize(nmpc_pack_request(&kL, &h, q.y, q.u, q.r, b.data(), b.size()));
    return b;
}

void fix_crc(std::vector<uint8_t>& b) {
    const uint32_t c = nmpc_crc32(b.data(), b.size() - 4);
    for (int i = 0; i < 4; ++i) b[b.size() - 4 + i] = static_cast<uint8_t>(c >> (8 * i));
}

int unpack(const std::vector<uint8_t>& b) {
    nmpc_header h;
    double y[4], u[3], r[16];
    return nmpc_unpack_request(&kL, b.data(), b.size(), &h, y, u, r);
}

}  // namespace

TEST(Proto, Crc32CheckValue) {
    const char* s = "123456789";
    EXPECT_EQ(nmpc_crc32(reinterpret_cast<const uint8_t*>(s), 9), 0xCBF43926u);
    EXPECT_EQ(nmpc_crc32(nullptr, 0), 0u);
}

TEST(Proto, SizesFollowTheLayout) {
    EXPECT_EQ(nmpc_request_size(&kL, NMPC_FMT_F64), 32u + (4 + 3 + 16) * 8u + 4u);
    EXPECT_EQ(nmpc_request_size(&kL, NMPC_FMT_F32), 32u + (4 + 3 + 16) * 4u + 4u);
    EXPECT_EQ(nmpc_reply_size(&kL, NMPC_FMT_F64), 32u + 3 * 8u + 20u + 4u);
    EXPECT_EQ(nmpc_reply_size(&kL, 7), 0u);
}

TEST(Proto, HeaderIsLittleEndianOnTheWire) {
    const auto b = pack_req(NMPC_FMT_F64, 0x01020304u, NMPC_REQ_ENABLE | NMPC_REQ_RESTART);
    ASSERT_EQ(b.size(), 220u);
    EXPECT_EQ(std::string(reinterpret_cast<const char*>(b.data()), 4), "NMPC");
    EXPECT_EQ(b[4], 1);  // version
    EXPECT_EQ(b[5], NMPC_MSG_REQUEST);
    EXPECT_EQ(b[6], NMPC_FMT_F64);
    EXPECT_EQ(b[7], 0);
    EXPECT_EQ(b[8], 0x06);  // hash, low byte first
    EXPECT_EQ(b[15], 0xc8);
    EXPECT_EQ(b[16], 0x44);  // session
    EXPECT_EQ(b[20], 0x04);  // seq
    EXPECT_EQ(b[23], 0x01);
    EXPECT_EQ(b[24], 77);  // cycle
    EXPECT_EQ(b[28], 0x03);  // flags
    EXPECT_EQ(b[30] | (b[31] << 8), 184);  // payload length
    // first real: 3.1 as binary64, little-endian
    uint64_t bits;
    const double v = 3.1;
    std::memcpy(&bits, &v, 8);
    for (int i = 0; i < 8; ++i) EXPECT_EQ(b[32 + i], static_cast<uint8_t>(bits >> (8 * i)));
}

TEST(Proto, RequestRoundTripF64IsExact) {
    const Req q;
    const auto b = pack_req(NMPC_FMT_F64);
    nmpc_header h;
    double y[4], u[3], r[16];
    ASSERT_EQ(nmpc_unpack_request(&kL, b.data(), b.size(), &h, y, u, r), NMPC_OK);
    EXPECT_EQ(h.seq, 5u);
    EXPECT_EQ(h.session, 0x11223344u);
    EXPECT_EQ(h.cycle, 77u);
    EXPECT_EQ(h.flags, NMPC_REQ_ENABLE);
    EXPECT_EQ(h.format, NMPC_FMT_F64);
    for (int i = 0; i < 4; ++i) EXPECT_EQ(y[i], q.y[i]);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(u[i], q.u[i]);
    for (int i = 0; i < 16; ++i) EXPECT_EQ(r[i], q.r[i]);
}

TEST(Proto, RequestRoundTripF32RoundsToFloat) {
    const Req q;
    const auto b = pack_req(NMPC_FMT_F32);
    EXPECT_EQ(b.size(), 128u);
    nmpc_header h;
    double y[4], u[3], r[16];
    ASSERT_EQ(nmpc_unpack_request(&kL, b.data(), b.size(), &h, y, u, r), NMPC_OK);
    for (int i = 0; i < 4; ++i) EXPECT_EQ(y[i], static_cast<double>(static_cast<float>(q.y[i])));
}

TEST(Proto, ReplyRoundTrip) {
    nmpc_header h{};
    h.format = NMPC_FMT_F64;
    h.seq = 9;
    h.flags = NMPC_REP_FALLBACK | NMPC_REP_DEADLINE;
    const double u[3] = {1.0, 0.25, 300.5};
    nmpc_reply_stats st{};
    st.solver_status = -1;
    st.sqp_iterations = 3;
    st.qp_iterations = 40;
    st.solve_time_us = 1234;
    st.turnaround_us = 1500;
    st.dropped_total = 17;
    uint8_t buf[256];
    const size_t n = nmpc_pack_reply(&kL, &h, u, &st, buf, sizeof buf);
    ASSERT_EQ(n, 80u);
    nmpc_header h2;
    double u2[3];
    nmpc_reply_stats st2;
    ASSERT_EQ(nmpc_unpack_reply(&kL, buf, n, &h2, u2, &st2), NMPC_OK);
    EXPECT_EQ(h2.seq, 9u);
    EXPECT_EQ(h2.flags, h.flags);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(u2[i], u[i]);
    EXPECT_EQ(st2.solver_status, -1);
    EXPECT_EQ(st2.sqp_iterations, 3);
    EXPECT_EQ(st2.qp_iterations, 40);
    EXPECT_EQ(st2.solve_time_us, 1234u);
    EXPECT_EQ(st2.turnaround_us, 1500u);
    EXPECT_EQ(st2.dropped_total, 17u);
    // a reply is not a request
    double y[4], ua[3], r[16];
    EXPECT_EQ(nmpc_unpack_request(&kL, buf, n, &h2, y, ua, r), NMPC_E_FORMAT);
}

TEST(Proto, EveryBadDatagramIsRejectedWithItsReason) {
    const auto good = pack_req(NMPC_FMT_F64);
    ASSERT_EQ(unpack(good), NMPC_OK);
    auto b = good;
    b.resize(20);
    EXPECT_EQ(unpack(b), NMPC_E_SHORT);
    b = good;
    b.pop_back();
    EXPECT_EQ(unpack(b), NMPC_E_SHORT);
    b = good;
    b.push_back(0);
    EXPECT_EQ(unpack(b), NMPC_E_LONG);
    b = good;
    b[0] ^= 1;
    EXPECT_EQ(unpack(b), NMPC_E_MAGIC);
    b = good;
    b[4] = 2;
    fix_crc(b);
    EXPECT_EQ(unpack(b), NMPC_E_VERSION);
    b = good;
    b[6] = 9;
    fix_crc(b);
    EXPECT_EQ(unpack(b), NMPC_E_FORMAT);
    b = good;
    b[7] = 1;
    fix_crc(b);
    EXPECT_EQ(unpack(b), NMPC_E_FORMAT);
    b = good;
    b[30] ^= 1;
    fix_crc(b);
    EXPECT_EQ(unpack(b), NMPC_E_LENGTH);
    b = good;
    b[100] ^= 0x10;
    EXPECT_EQ(unpack(b), NMPC_E_CRC);
    b = good;
    b[8] ^= 1;
    fix_crc(b);
    EXPECT_EQ(unpack(b), NMPC_E_HASH);
    b = good;
    b[28] |= 0x80;  // unknown request flag
    fix_crc(b);
    EXPECT_EQ(unpack(b), NMPC_E_FORMAT);
    Req q;
    q.r[7] = NAN;
    EXPECT_EQ(unpack(pack_req(NMPC_FMT_F64, 5, NMPC_REQ_ENABLE, q)), NMPC_E_NONFINITE);
    q = Req();
    q.u[1] = INFINITY;
    EXPECT_EQ(unpack(pack_req(NMPC_FMT_F32, 5, NMPC_REQ_ENABLE, q)), NMPC_E_NONFINITE);
    q = Req();
    q.y[0] = 1e39;  // finite double, infinite float
    EXPECT_EQ(unpack(pack_req(NMPC_FMT_F32, 5, NMPC_REQ_ENABLE, q)), NMPC_E_NONFINITE);
}

TEST(Proto, RejectedDatagramLeavesOutputsUntouched) {
    auto b = pack_req(NMPC_FMT_F64);
    b[60] ^= 0xFF;
    nmpc_header h{};
    h.seq = 1234;
    double y[4] = {-1, -1, -1, -1}, u[3] = {-2, -2, -2}, r[16];
    for (double& v : r) v = -3;
    EXPECT_EQ(nmpc_unpack_request(&kL, b.data(), b.size(), &h, y, u, r), NMPC_E_CRC);
    EXPECT_EQ(h.seq, 1234u);
    for (double v : y) EXPECT_EQ(v, -1);
    for (double v : u) EXPECT_EQ(v, -2);
    for (double v : r) EXPECT_EQ(v, -3);
}

TEST(Proto, PackRejectsBadArguments) {
    nmpc_header h{};
    h.format = NMPC_FMT_F64;
    Req q;
    uint8_t small[100];
    EXPECT_EQ(nmpc_pack_request(&kL, &h, q.y, q.u, q.r, small, sizeof small), 0u);
    h.format = 3;
    uint8_t big[512];
    EXPECT_EQ(nmpc_pack_request(&kL, &h, q.y, q.u, q.r, big, sizeof big), 0u);
    const nmpc_layout huge = {200, 3, 4, 0};
    h.format = NMPC_FMT_F64;
    std::vector<double> y(200), r(800);
    std::vector<uint8_t> out(20000);
    EXPECT_EQ(nmpc_pack_request(&huge, &h, y.data(), q.u, r.data(), out.data(), out.size()), 0u);
}

TEST(Proto, ParseHash) {
    uint64_t v = 0;
    EXPECT_EQ(nmpc_parse_hash("c8fed775f12d5006", &v), 0);
    EXPECT_EQ(v, 0xc8fed775f12d5006ull);
    EXPECT_EQ(nmpc_parse_hash("C8FED775F12D5006", &v), 0);
    EXPECT_EQ(nmpc_parse_hash("c8fed775f12d500", &v), -1);
    EXPECT_EQ(nmpc_parse_hash("c8fed775f12d50060", &v), -1);
    EXPECT_EQ(nmpc_parse_hash("c8fed775f12d500g", &v), -1);
}

// Every input the fuzzer ever found (runtime/fuzz/regressions/packet) goes through the parsers here too,
// so the sanitizer build of the unit tests covers them.
TEST(Proto, FuzzRegressionInputs) {
    // fuzz_packet's layouts; the first is the generated network's
    nmpc_layout layouts[4] = {{4, 3, 4, 0x0123456789abcdefull}, {1, 1, 1, 0x0123456789abcdefull},
                              {8, 4, 11, 0xfedcba9876543210ull}, {2, 2, 30, 0}};
    {
        rt_options o;
        rt_options_defaults(&o);
        std::strcpy(o.ecu_addr, "any");
        char err[256];
        rt_server* s = rt_server_create(&o, err, sizeof err);
        ASSERT_NE(s, nullptr) << err;
        layouts[0] = *rt_server_layout(s);
        rt_server_destroy(s);
    }
    DIR* d = opendir(RT_FUZZ_REGRESSIONS);
    ASSERT_NE(d, nullptr);
    int n = 0;
    while (dirent* e = readdir(d)) {
        const std::string name = e->d_name;
        if (name == "." || name == ".." || name == "README") continue;
        std::ifstream f(std::string(RT_FUZZ_REGRESSIONS) + "/" + name, std::ios::binary);
        std::vector<uint8_t> data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
        if (data.empty()) continue;
        const nmpc_layout& l = layouts[data[0] & 3];
        nmpc_header h;
        double y[256], u[256], r[256];
        nmpc_reply_stats st;
        (void)nmpc_unpack_request(&l, data.data() + 1, data.size() - 1, &h, y, u, r);
        (void)nmpc_unpack_reply(&l, data.data() + 1, data.size() - 1, &h, u, &st);
        (void)nmpc_peek_header(data.data() + 1, data.size() - 1, &h);
        ++n;
    }
    closedir(d);
    SUCCEED() << n << " regression inputs";
}
