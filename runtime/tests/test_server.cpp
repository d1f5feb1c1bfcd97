// rt_server without sockets: checks, counters, sequence and session rules, disabled mode, deadline and
// solver-failure fallbacks. Model-agnostic: sizes come from the server's layout.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "rt_server.h"

namespace {

sockaddr_in addr(const char* ip, int port) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    inet_pton(AF_INET, ip, &a.sin_addr);
    return a;
}

struct Server {
    rt_server* s = nullptr;
    nmpc_layout L{};
    sockaddr_in ecu = addr("10.1.1.1", 4000);
    double lo[64], hi[64];
    explicit Server(rt_options o) {
        char err[512];
        s = rt_server_create(&o, err, sizeof err);
        EXPECT_NE(s, nullptr) << err;
        L = *rt_server_layout(s);
    }
    static rt_options defaults() {
        rt_options o;
        rt_options_defaults(&o);
        std::strcpy(o.ecu_addr, "10.1.1.1");
        o.deadline_ms = 5000;
        return o;
    }
    Server() : Server(defaults()) {}
    ~Server() { rt_server_destroy(s); }
    const rt_counters& c() const { return *rt_server_counters(s); }
};

// plausible measurement: mid-range values (the first NY and NU of a typical engine point, any model)
struct Request {
    nmpc_header h{};
    std::vector<double> y, u, r;
    explicit Request(const nmpc_layout& L, uint32_t seq, uint16_t flags = NMPC_REQ_ENABLE, uint32_t session = 42) {
        h.format = NMPC_FMT_F64;
        h.session = session;
        h.seq = seq;
        h.cycle = seq;
        h.flags = flags;
        y.assign(L.ny, 0.0);
        u.assign(L.nu, 0.0);
        r.assign(static_cast<size_t>(L.n_ref) * L.ny, 0.0);
        static const double y0[] = {3.0, 6.0, 100.0, 4.0};
        static const double u0[] = {0.9, 0.3, 210.0};
        for (size_t i = 0; i < y.size(); ++i) y[i] = i < 4 ? y0[i] + 0.01 * seq : 1.0;
        for (size_t i = 0; i < u.size(); ++i) u[i] = i < 3 ? u0[i] : 0.0;
        for (size_t i = 0; i < r.size(); ++i) r[i] = y0[i % L.ny < 4 ? i % L.ny : 0];
    }
    std::vector<uint8_t> bytes(const nmpc_layout& L) const {
        std::vector<uint8_t> b(NMPC_PROTO_MAX_DATAGRAM);
        b.resize(nmpc_pack_request(&L, &h, y.data(), u.data(), r.data(), b.data(), b.size()));
        return b;
    }
};

struct Reply {
    size_t n = 0;
    nmpc_header h{};
    std::vector<double> u;
    nmpc_reply_stats st{};
    rt_cycle_record rec{};
    int rc = -1;
};

Reply send(Server& sv, const std::vector<uint8_t>& b, const sockaddr_in* from = nullptr) {
    Reply r;
    uint8_t out[NMPC_PROTO_MAX_DATAGRAM];
    const sockaddr_in& src = from ? *from : sv.ecu;
    r.n = rt_server_handle(sv.s, b.data(), b.size(), reinterpret_cast<const sockaddr*>(&src), sizeof src, rt_now(),
                           out, sizeof out, &r.rec);
    r.u.assign(sv.L.nu, NAN);
    if (r.n) r.rc = nmpc_unpack_reply(&sv.L, out, r.n, &r.h, r.u.data(), &r.st);
    return r;
}

void fix_crc(std::vector<uint8_t>& b) {
    const uint32_t c = nmpc_crc32(b.data(), b.size() - 4);
    for (int i = 0; i < 4; ++i) b[b.size() - 4 + i] = static_cast<uint8_t>(c >> (8 * i));
}

}  // namespace

TEST(Server, LayoutFollowsTheGeneratedSizes) {
    Server sv;
    EXPECT_GT(sv.L.ny, 0);
    EXPECT_GT(sv.L.nu, 0);
    EXPECT_GE(sv.L.n_ref, 2);
    uint64_t h;
    ASSERT_EQ(nmpc_parse_hash(rt_server_spec_hash(), &h), 0);
    EXPECT_EQ(sv.L.spec_hash, h);
}

TEST(Server, AnswersAValidRequest) {
    Server sv;
    const auto r = send(sv, Request(sv.L, 1, NMPC_REQ_ENABLE | NMPC_REQ_RESTART).bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    ASSERT_EQ(r.rc, NMPC_OK);
    EXPECT_EQ(r.h.seq, 1u);
    EXPECT_EQ(r.h.session, 42u);
    EXPECT_EQ(r.h.cycle, 1u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_RESTARTED);
    EXPECT_FALSE(r.h.flags & NMPC_REP_FALLBACK);
    EXPECT_GE(r.st.solver_status, 0);
    EXPECT_GE(r.st.sqp_iterations, 1);
    EXPECT_GE(r.st.qp_iterations, 1);
    for (double v : r.u) EXPECT_TRUE(std::isfinite(v));
    EXPECT_EQ(sv.c().replies, 1u);
    EXPECT_EQ(sv.c().restarts, 1u);
}

// The heart of the robustness rule: two servers, one fed only the good packets, the other the same good
// packets with every kind of bad one in between. Every bad one is counted under its reason, gets no reply,
// and the replies to the good ones are bit-identical.
TEST(Server, BadPacketsAreCountedAndNeverChangeTheControllerState) {
    Server clean, dirty;
    const nmpc_layout& L = clean.L;
    const sockaddr_in foreign = addr("10.1.1.2", 4000);
    std::vector<uint8_t> prev;
    for (uint32_t seq = 1; seq <= 12; ++seq) {
        const Request good(L, seq, static_cast<uint16_t>(NMPC_REQ_ENABLE | (seq == 1 ? NMPC_REQ_RESTART : 0)));
        const auto gb = good.bytes(L);
        if (seq > 1) {
            std::vector<std::pair<int, std::vector<uint8_t>>> bad;
            auto b = gb;
            b.resize(b.size() - 1);
            bad.push_back({RT_DROP_SHORT, b});
            bad.push_back({RT_DROP_SHORT, std::vector<uint8_t>(gb.begin(), gb.begin() + 10)});
            b = gb;
            b.push_back(0);
            bad.push_back({RT_DROP_LONG, b});
            b = gb;
            b[1] = 'X';
            bad.push_back({RT_DROP_MAGIC, b});
            b = gb;
            b[4] = 9;
            fix_crc(b);
            bad.push_back({RT_DROP_VERSION, b});
            b = gb;
            b[5] = NMPC_MSG_REPLY;
            fix_crc(b);
            bad.push_back({RT_DROP_FORMAT, b});
            b = gb;
            b[30] ^= 4;
            fix_crc(b);
            bad.push_back({RT_DROP_LENGTH, b});
            b = gb;
            b[40] ^= 0x01;
            bad.push_back({RT_DROP_CRC, b});
            nmpc_layout other = L;
            other.spec_hash ^= 0x8000000000000000ull;
            b.assign(NMPC_PROTO_MAX_DATAGRAM, 0);
            b.resize(nmpc_pack_request(&other, &good.h, good.y.data(), good.u.data(), good.r.data(), b.data(), b.size()));
            bad.push_back({RT_DROP_HASH, b});
            Request q = good;
            q.y[0] = NAN;
            bad.push_back({RT_DROP_NONFINITE, q.bytes(L)});
            q = good;
            q.r.back() = -INFINITY;
            bad.push_back({RT_DROP_NONFINITE, q.bytes(L)});
            q = good;
            q.y[0] = 1e7;  // beyond --max-abs
            bad.push_back({RT_DROP_RANGE, q.bytes(L)});
            q = good;
            q.u[0] = 1e5;  // outside the hardware bounds
            bad.push_back({RT_DROP_RANGE, q.bytes(L)});
            bad.push_back({RT_DROP_STALE, prev});  // repeat of the last one
            bad.push_back({RT_DROP_STALE, Request(L, seq - 1 > 0 ? seq - 1 : 0).bytes(L)});
            bad.push_back({RT_DROP_STALE, Request(L, 0).bytes(L)});  // precedes
            bad.push_back({RT_DROP_SESSION, Request(L, seq + 5, NMPC_REQ_ENABLE, 43).bytes(L)});
            q = good;
            q.h.flags = NMPC_REQ_ENABLE | NMPC_REQ_RESET;
            q.h.seq = seq + 100;
            bad.push_back({RT_DROP_FOREIGN, q.bytes(L)});  // sent from another address below
            for (const auto& [reason, bytes] : bad) {
                const auto before = dirty.c();
                const auto r = send(dirty, bytes, reason == RT_DROP_FOREIGN ? &foreign : nullptr);
                EXPECT_EQ(r.n, 0u) << rt_drop_reason_name(reason);
                EXPECT_EQ(dirty.c().drop[reason], before.drop[reason] + 1) << rt_drop_reason_name(reason);
                EXPECT_EQ(dirty.c().dropped, before.dropped + 1);
                EXPECT_EQ(dirty.c().accepted, before.accepted);
            }
            // a foreign port is foreign too when the port is configured
        }
        const auto rc = send(clean, gb), rd = send(dirty, gb);
        ASSERT_GT(rc.n, 0u);
        ASSERT_GT(rd.n, 0u);
        for (size_t j = 0; j < rc.u.size(); ++j) EXPECT_EQ(rc.u[j], rd.u[j]) << "seq " << seq;
        EXPECT_EQ(rc.st.solver_status, rd.st.solver_status);
        EXPECT_EQ(rd.st.dropped_total, dirty.c().dropped);
        prev = gb;
    }
    EXPECT_EQ(clean.c().dropped, 0u);
    EXPECT_EQ(dirty.c().accepted, 12u);
    EXPECT_EQ(dirty.c().dropped, 11u * 18u);
}

TEST(Server, EcuPortIsCheckedWhenConfigured) {
    rt_options o = Server::defaults();
    o.ecu_port = 4000;
    Server sv(o);
    const sockaddr_in other_port = addr("10.1.1.1", 4001);
    EXPECT_EQ(send(sv, Request(sv.L, 1).bytes(sv.L), &other_port).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_FOREIGN], 1u);
    EXPECT_GT(send(sv, Request(sv.L, 1).bytes(sv.L)).n, 0u);
}

TEST(Server, SequenceGapsAreCounted) {
    Server sv;
    EXPECT_GT(send(sv, Request(sv.L, 10).bytes(sv.L)).n, 0u);
    EXPECT_GT(send(sv, Request(sv.L, 11).bytes(sv.L)).n, 0u);
    EXPECT_GT(send(sv, Request(sv.L, 15).bytes(sv.L)).n, 0u);
    EXPECT_EQ(sv.c().seq_gaps, 3u);
}

TEST(Server, EcuRestartStartsANewSessionAndRetiresTheOld) {
    Server sv;
    ASSERT_GT(send(sv, Request(sv.L, 100, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 1).bytes(sv.L)).n, 0u);
    ASSERT_GT(send(sv, Request(sv.L, 101, NMPC_REQ_ENABLE, 1).bytes(sv.L)).n, 0u);
    // another session without RESTART: dropped
    EXPECT_EQ(send(sv, Request(sv.L, 0, NMPC_REQ_ENABLE, 2).bytes(sv.L)).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_SESSION], 1u);
    // the ECU restarts: session 2, sequence from 0, RESTART until it hears back
    auto r = send(sv, Request(sv.L, 0, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 2).bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_RESTARTED);
    EXPECT_EQ(sv.c().restarts, 2u);
    r = send(sv, Request(sv.L, 1, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 2).bytes(sv.L));  // reply was lost
    ASSERT_GT(r.n, 0u);
    EXPECT_FALSE(r.h.flags & NMPC_REP_RESTARTED);  // same session: no second reset
    EXPECT_EQ(sv.c().restarts, 2u);
    // late packets of the old session, even with RESTART, are refused
    EXPECT_EQ(send(sv, Request(sv.L, 102, NMPC_REQ_ENABLE, 1).bytes(sv.L)).n, 0u);
    EXPECT_EQ(send(sv, Request(sv.L, 103, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 1).bytes(sv.L)).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_SESSION], 3u);
    // a duplicate of the restart packet is stale
    EXPECT_EQ(send(sv, Request(sv.L, 0, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 2).bytes(sv.L)).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_STALE], 1u);
}

TEST(Server, ResetFlagResetsTheController) {
    Server sv;
    ASSERT_GT(send(sv, Request(sv.L, 1).bytes(sv.L)).n, 0u);
    const auto r = send(sv, Request(sv.L, 2, NMPC_REQ_ENABLE | NMPC_REQ_RESET).bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_RESTARTED);
    EXPECT_EQ(sv.c().resets, 1u);
}

TEST(Server, DisabledEchoesTheAppliedInput) {
    Server sv;
    const Request q(sv.L, 1, 0);
    const auto r = send(sv, q.bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_DISABLED);
    EXPECT_EQ(r.st.solver_status, -1);
    for (size_t j = 0; j < q.u.size(); ++j) EXPECT_EQ(r.u[j], q.u[j]);
    EXPECT_EQ(sv.c().disabled, 1u);
    EXPECT_EQ(sv.c().solves, 0u);
}

TEST(Server, PayloadFormatPolicy) {
    Server autosv;
    Request q(autosv.L, 1);
    q.h.format = NMPC_FMT_F32;
    auto r = send(autosv, q.bytes(autosv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_EQ(r.h.format, NMPC_FMT_F32);  // replies in kind
    EXPECT_EQ(r.n, nmpc_reply_size(&autosv.L, NMPC_FMT_F32));
    rt_options o = Server::defaults();
    o.payload = RT_PAYLOAD_F64;
    Server f64(o);
    q.h.seq = 1;
    EXPECT_EQ(send(f64, q.bytes(f64.L)).n, 0u);
    EXPECT_EQ(f64.c().drop[RT_DROP_FORMAT], 1u);
}

// A deadline overrun sends the previous plan shifted by one stage (the last stage repeated), clamped.
TEST(Server, DeadlineOverrunSendsTheShiftedPlan) {
    Server sv;
    const int nu = sv.L.nu, nh = sv.L.n_ref - 1;
    for (uint32_t k = 1; k <= 5; ++k) ASSERT_GT(send(sv, Request(sv.L, k).bytes(sv.L)).n, 0u);
    std::vector<double> plan(static_cast<size_t>(nh * nu));
    ASSERT_EQ(rt_server_fallback_plan(sv.s, plan.data(), nh), nh);
    rt_server_set_deadline(sv.s, 0.001);  // 1 us: every solve is late
    for (int miss = 1; miss <= nh + 1; ++miss) {
        const auto r = send(sv, Request(sv.L, 5 + miss).bytes(sv.L));
        ASSERT_GT(r.n, 0u);
        EXPECT_TRUE(r.h.flags & NMPC_REP_FALLBACK);
        EXPECT_TRUE(r.h.flags & NMPC_REP_DEADLINE);
        const int stage = miss < nh ? miss : nh - 1;
        for (int j = 0; j < nu; ++j) EXPECT_EQ(r.u[j], plan[static_cast<size_t>(stage * nu + j)]) << "miss " << miss;
    }
    EXPECT_EQ(sv.c().deadline_misses, static_cast<unsigned long long>(nh + 1));
    EXPECT_EQ(sv.c().fallbacks, static_cast<unsigned long long>(nh + 1));
    // the runtime recovers when the deadline allows again (a late solve may still be running)
    rt_server_set_deadline(sv.s, 5000);
    const auto r = send(sv, Request(sv.L, 20).bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_FALSE(r.h.flags & NMPC_REP_DEADLINE);
}

TEST(Server, DeadlineWithoutAPlanHoldsTheAppliedInput) {
    rt_options o = Server::defaults();
    o.deadline_ms = 0.001;
    Server sv(o);
    const Request q(sv.L, 1);
    const auto r = send(sv, q.bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_DEADLINE);
    for (size_t j = 0; j < q.u.size(); ++j) EXPECT_EQ(r.u[j], q.u[j]);
}

// A QP limited to one iteration cannot converge: the solver reports a failure and returns its fallback;
// the runtime flags it.
TEST(Server, SolverFailureIsFlagged) {
    rt_options o = Server::defaults();
    o.qp_max_iterations = 1;
    o.mode = RT_MODE_SQP;
    Server sv(o);
    int failures = 0;
    for (uint32_t k = 1; k <= 5; ++k) {
        const auto r = send(sv, Request(sv.L, k).bytes(sv.L));
        ASSERT_GT(r.n, 0u);
        const bool fail = r.h.flags & NMPC_REP_SOLVER_FAIL;
        EXPECT_EQ(fail, (r.h.flags & NMPC_REP_FALLBACK) != 0);
        failures += fail;
        for (double v : r.u) EXPECT_TRUE(std::isfinite(v));
    }
    EXPECT_GT(failures, 0);
    EXPECT_EQ(sv.c().solver_failures, static_cast<unsigned long long>(failures));
}

TEST(Server, StatsLineHasEveryCounter) {
    Server sv;
    send(sv, Request(sv.L, 1).bytes(sv.L));
    char line[2048];
    rt_server_format_stats(sv.s, line, sizeof line);
    const std::string s = line;
    for (const char* k : {"rx=1", "accepted=1", "replies=1", "dropped=0", "drop_crc=0", "drop_foreign=0",
                          "drop_stale=0", "fallbacks=0", "deadline_misses=0", "restarts=0", "solve_us_max="})
        EXPECT_NE(s.find(k), std::string::npos) << k << " in " << s;
}
