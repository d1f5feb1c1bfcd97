// rt_server without sockets: checks, counters, sequence and session rules, disabled mode, deadline and
// solver-failure fallbacks. Model-agnostic: sizes come from the server's layout.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <regex>
#include <string>
#include <sys/stat.h>
#include <memory>
#include <vector>

#include "rt_key.h"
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
    rt_key key{};        // with a key: send() tags requests (unless untagged) and checks the reply's tag
    bool keyed = false;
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

// t_rx < 0: the datagram arrives now
Reply send(Server& sv, std::vector<uint8_t> b, const sockaddr_in* from = nullptr, double t_rx = -1,
           bool untagged = false) {
    Reply r;
    uint8_t out[NMPC_PROTO_MAX_DATAGRAM];
    const sockaddr_in& src = from ? *from : sv.ecu;
    if (sv.keyed && !untagged) {
        const size_t n = b.size();
        b.resize(n + NMPC_PROTO_TAG_SIZE);
        EXPECT_EQ(nmpc_tag_append(b.data(), n, b.size(), rt_key_mac, &sv.key), b.size());
    }
    r.n = rt_server_handle(sv.s, b.data(), b.size(), reinterpret_cast<const sockaddr*>(&src), sizeof src,
                           t_rx < 0 ? rt_now() : t_rx, out, sizeof out, &r.rec);
    r.u.assign(sv.L.nu, NAN);
    size_t n = r.n;
    if (n && sv.keyed) n = nmpc_tag_check(out, n, rt_key_mac, &sv.key);
    if (n) r.rc = nmpc_unpack_reply(&sv.L, out, n, &r.h, r.u.data(), &r.st);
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
    // (qp_iterations counts the active set's changes: 0 when no bound is active at the solution, as
    // with the HCCI spec at this request since it has no NOx lower bound)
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
    rt_options o = Server::defaults();
    o.ecu_port = 4000;  // a RESTART from the pinned address and port needs no other proof
    Server sv(o);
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
        // an IMEP reference above the 6 bar soft bound, so that the QP must change its active set more
        // than once (at the plain request no bound is active and one change is enough)
        Request q(sv.L, k);
        for (size_t i = 0; i < q.r.size(); i += static_cast<size_t>(sv.L.ny)) q.r[i] = 8.0;
        const auto r = send(sv, q.bytes(sv.L));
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
                          "drop_stale=0", "drop_auth=0", "drop_implausible=0", "kernel_drops=0", "fallbacks=0",
                          "deadline_misses=0", "stale_requests=0", "restarts=1", "solve_us_max=", "queue_us_max="})
        EXPECT_NE(s.find(k), std::string::npos) << k << " in " << s;
}

// ---- issue 23: no single packet takes over or freezes the session ----

// Without a key and with --ecu ADDR (no port), a RESTART of another session from the ECU's address needs
// the current session to be idle for --session-timeout-ms: one forged packet cannot retire a live session.
TEST(Server, RestartWithoutProofCannotTakeOverALiveSession) {
    rt_options o = Server::defaults();
    o.session_timeout_ms = 50;
    Server sv(o);
    const sockaddr_in other_port = addr("10.1.1.1", 4999);
    ASSERT_GT(send(sv, Request(sv.L, 1, NMPC_REQ_ENABLE, 1).bytes(sv.L)).n, 0u);
    EXPECT_EQ(send(sv, Request(sv.L, 0, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 66).bytes(sv.L), &other_port).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_SESSION], 1u);
    const auto r = send(sv, Request(sv.L, 2, NMPC_REQ_ENABLE, 1).bytes(sv.L));  // the ECU goes on
    ASSERT_GT(r.n, 0u);
    EXPECT_EQ(r.h.session, 1u);
    // the ECU restarted (its old session fell silent): the new session is accepted after the timeout
    const double t_idle = rt_now() + 0.051;
    const auto r2 = send(sv, Request(sv.L, 0, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 2).bytes(sv.L), &other_port, t_idle);
    ASSERT_GT(r2.n, 0u);
    EXPECT_TRUE(r2.h.flags & NMPC_REP_RESTARTED);
    EXPECT_EQ(sv.c().restarts, 2u);
}

// seq = 0xFFFFFFFF (or any jump beyond the window) is stale and does not move the sequence; the
// sequence wraps through 0 like any other step.
TEST(Server, SequenceJumpCannotFreezeTheSession) {
    Server sv;
    auto at = [&sv](uint32_t seq) {  // the measurement of seq 1 (Request's values depend on seq)
        Request q(sv.L, seq);
        q.y = Request(sv.L, 1).y;
        return q.bytes(sv.L);
    };
    ASSERT_GT(send(sv, at(5)).n, 0u);
    EXPECT_EQ(send(sv, at(0xFFFFFFFFu)).n, 0u);
    EXPECT_EQ(send(sv, at(5 + RT_SEQ_WINDOW + 1)).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_STALE], 2u);
    EXPECT_GT(send(sv, at(6)).n, 0u);
    EXPECT_GT(send(sv, at(6 + RT_SEQ_WINDOW)).n, 0u);  // the window's far end
    EXPECT_EQ(sv.c().seq_gaps, RT_SEQ_WINDOW - 1u);
    Server wrap;
    for (uint32_t seq : {0xFFFFFFFEu, 0xFFFFFFFFu, 0u, 1u}) EXPECT_GT(send(wrap, at(seq)).n, 0u) << seq;
    EXPECT_EQ(wrap.c().seq_gaps, 0u);
}

// The first reply after the runtime starts says RESTARTED even when the ECU's session is an old one.
TEST(Server, FirstReplyAfterARuntimeStartIsRestarted) {
    Server sv;
    const auto r = send(sv, Request(sv.L, 500, NMPC_REQ_ENABLE).bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_RESTARTED);
    EXPECT_FALSE(send(sv, Request(sv.L, 501).bytes(sv.L)).h.flags & NMPC_REP_RESTARTED);
}

std::string write_key(const std::string& name, const std::string& hex, mode_t mode = 0600) {
    const std::string path = std::string(RT_TEST_TMP) + "/" + name;
    std::remove(path.c_str());
    std::ofstream(path) << hex;
    chmod(path.c_str(), mode);
    return path;
}

const char* kKeyHex = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n";

// With a key every datagram needs a valid tag; a tagged RESTART is the proof that replaces a session at
// once, from any port.
TEST(Server, SharedKeyAuthenticatesEveryDatagram) {
    if (!rt_key_supported()) GTEST_SKIP() << "built without Nettle";
    rt_options o = Server::defaults();
    const std::string path = write_key("server.key", kKeyHex);
    std::strcpy(o.key_path, path.c_str());
    Server sv(o);
    char err[256];
    ASSERT_EQ(rt_key_load(&sv.key, path.c_str(), err, sizeof err), 0) << err;
    sv.keyed = true;
    auto r = send(sv, Request(sv.L, 1, NMPC_REQ_ENABLE, 1).bytes(sv.L));
    ASSERT_GT(r.n, 0u);
    EXPECT_EQ(r.rc, NMPC_OK);  // the reply's tag checked in send()
    EXPECT_EQ(send(sv, Request(sv.L, 2, NMPC_REQ_ENABLE, 1).bytes(sv.L), nullptr, -1, true).n, 0u);  // untagged
    auto forged = Request(sv.L, 2, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 7).bytes(sv.L);
    forged.resize(forged.size() + NMPC_PROTO_TAG_SIZE, 0xA5);
    EXPECT_EQ(send(sv, forged, nullptr, -1, true).n, 0u);
    EXPECT_EQ(send(sv, std::vector<uint8_t>(8, 0), nullptr, -1, true).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_AUTH], 3u);
    const sockaddr_in other_port = addr("10.1.1.1", 4999);
    r = send(sv, Request(sv.L, 0, NMPC_REQ_ENABLE | NMPC_REQ_RESTART, 2).bytes(sv.L), &other_port);
    ASSERT_GT(r.n, 0u);
    EXPECT_TRUE(r.h.flags & NMPC_REP_RESTARTED);
    EXPECT_EQ(sv.c().restarts, 2u);
}

TEST(Server, BadKeyFilesAreRefusedNamingTheFile) {
    if (!rt_key_supported()) GTEST_SKIP() << "built without Nettle";
    rt_key k;
    char err[512];
    const std::string shared = write_key("open.key", kKeyHex, 0644);
    EXPECT_EQ(rt_key_load(&k, shared.c_str(), err, sizeof err), -1);
    EXPECT_NE(std::string(err).find("open.key: readable or writable by group or others"), std::string::npos) << err;
    const std::string shortk = write_key("short.key", "0011223344");
    EXPECT_EQ(rt_key_load(&k, shortk.c_str(), err, sizeof err), -1);
    EXPECT_NE(std::string(err).find("expected an even number of 32..128 hex digits, got 10"), std::string::npos) << err;
    const std::string bad = write_key("bad.key", "zz0102030405060708090a0b0c0d0e0f");
    EXPECT_EQ(rt_key_load(&k, bad.c_str(), err, sizeof err), -1);
    EXPECT_NE(std::string(err).find("another character"), std::string::npos) << err;
    EXPECT_EQ(rt_key_load(&k, "/nonexistent/x.key", err, sizeof err), -1);
    EXPECT_NE(std::string(err).find("key /nonexistent/x.key: cannot open"), std::string::npos) << err;
}

// RFC 4231 test case 1 (key: 20 bytes 0x0b, data "Hi There"): the tag is the first 16 bytes of the MAC.
TEST(Server, MacIsHmacSha256TruncatedTo16Bytes) {
    if (!rt_key_supported()) GTEST_SKIP() << "built without Nettle";
    rt_key k{};
    uint8_t key[20];
    std::memset(key, 0x0b, sizeof key);
    rt_key_set(&k, key, sizeof key);
    const std::string data = "Hi There";
    uint8_t tag[NMPC_PROTO_TAG_SIZE];
    rt_key_mac(&k, reinterpret_cast<const uint8_t*>(data.data()), data.size(), tag);
    const uint8_t expected[16] = {0xb0, 0x34, 0x4c, 0x61, 0xd8, 0xdb, 0x38, 0x53,
                                  0x5c, 0xa8, 0xaf, 0xce, 0xaf, 0x0b, 0xf1, 0x2b};
    EXPECT_EQ(std::memcmp(tag, expected, 16), 0);
}

// DISABLED echoes u_applied clamped to the hardware bounds (it may exceed them by --input-tolerance).
TEST(Server, DisabledEchoIsClampedToTheHardwareBounds) {
    Server sv;
    std::vector<double> lo(sv.L.nu), hi(sv.L.nu);
    rt_server_input_bounds(sv.s, lo.data(), hi.data());
    for (uint32_t seq = 1; seq <= 2; ++seq) {
        Request q(sv.L, seq, 0);
        for (int j = 0; j < sv.L.nu; ++j) {  // outside by 0.9 of the tolerance: accepted
            const double scale = std::max({std::fabs(lo[j]), std::fabs(hi[j]), 1.0});
            q.u[j] = seq == 1 ? hi[j] + 0.9e-6 * scale : lo[j] - 0.9e-6 * scale;
        }
        const auto r = send(sv, q.bytes(sv.L));
        ASSERT_GT(r.n, 0u);
        EXPECT_TRUE(r.h.flags & NMPC_REP_DISABLED);
        for (int j = 0; j < sv.L.nu; ++j) EXPECT_EQ(r.u[j], seq == 1 ? hi[j] : lo[j]) << "input " << j;
    }
}

// The retired-session ring's index stays in range past 2^31 and 2^32 retired sessions: every retired
// session is still refused and the hardware bounds (next to the ring) are intact.
TEST(Server, RetiredSessionRingSurvivesTheIntLimits) {
    for (unsigned long long start : {0x7FFFFFFFull - 3, 0xFFFFFFFFull - 3}) {
        rt_options o = Server::defaults();
        o.ecu_port = 4000;
        Server sv(o);
        std::vector<double> lo(sv.L.nu), hi(sv.L.nu), lo2(sv.L.nu), hi2(sv.L.nu);
        rt_server_input_bounds(sv.s, lo.data(), hi.data());
        ASSERT_GT(send(sv, Request(sv.L, 0, NMPC_REQ_RESTART, 1000).bytes(sv.L)).n, 0u);
        rt_server_test_set_retired_count(sv.s, start);
        for (uint32_t k = 1; k <= 10; ++k) {
            const auto r = send(sv, Request(sv.L, 0, NMPC_REQ_RESTART, 1000 + k).bytes(sv.L));
            ASSERT_GT(r.n, 0u) << "restart " << k;
            for (int j = 0; j < sv.L.nu; ++j) {
                EXPECT_GE(r.u[j], lo[j]);
                EXPECT_LE(r.u[j], hi[j]);
            }
        }
        // the last eight retired sessions (1002..1009) are refused, with RESTART
        for (uint32_t k = 2; k <= 9; ++k)
            EXPECT_EQ(send(sv, Request(sv.L, 5, NMPC_REQ_RESTART, 1000 + k).bytes(sv.L)).n, 0u) << k;
        EXPECT_EQ(sv.c().drop[RT_DROP_SESSION], 8u);
        rt_server_input_bounds(sv.s, lo2.data(), hi2.data());
        EXPECT_EQ(lo, lo2);
        EXPECT_EQ(hi, hi2);
    }
}

// Measurements and references outside the spec's output range widened by --plausibility-margin, and
// measurements that move more than --max-step spans in one cycle, are dropped as implausible.
TEST(Server, ImplausibleMeasurementsAreDroppedAndHeld) {
    rt_options o = Server::defaults();
    o.plausibility_margin = 0.5;
    o.max_step = 0.5;
    Server sv(o);
    std::vector<double> ylo(sv.L.ny), yhi(sv.L.ny);
    rt_server_output_limits(sv.s, ylo.data(), yhi.data());
    ASSERT_GT(send(sv, Request(sv.L, 1).bytes(sv.L)).n, 0u);
    const Request base(sv.L, 2);
    for (int j = 0; j < sv.L.ny; ++j) EXPECT_LT(ylo[j], yhi[j]) << "output " << j << " has no range";
    Request q = base;
    q.y[0] = yhi[0] + 1e-9 * std::fabs(yhi[0]) + 1e-12;  // just above the limit
    EXPECT_EQ(send(sv, q.bytes(sv.L)).n, 0u);
    q = base;
    q.r[0] = ylo[0] - 1.0;
    EXPECT_EQ(send(sv, q.bytes(sv.L)).n, 0u);
    EXPECT_EQ(sv.c().drop[RT_DROP_IMPLAUSIBLE], 2u);
    // the step check (span = (hi - lo) / (1 + 2 * margin), step = 0.5 spans)
    const double span0 = (yhi[0] - ylo[0]) / 2.0;
    q = base;
    q.y[0] = base.y[0] + 0.51 * span0;
    if (q.y[0] <= yhi[0]) {
        EXPECT_EQ(send(sv, q.bytes(sv.L)).n, 0u);
        EXPECT_EQ(sv.c().drop[RT_DROP_IMPLAUSIBLE], 3u);
        q.h.flags = NMPC_REQ_ENABLE | NMPC_REQ_RESET;  // a reset starts afresh: no step check
        EXPECT_GT(send(sv, q.bytes(sv.L)).n, 0u);
    }
    // a dropped datagram does not move the step check's reference: a range-dropped wild value is followed by
    // a normal one, which is accepted
    Request wild(sv.L, 10);
    wild.y[0] = 1e7;
    wild.u[0] = 1e7;
    EXPECT_EQ(send(sv, wild.bytes(sv.L)).n, 0u);
    Request normal(sv.L, 11);
    normal.y[0] = q.y[0];
    EXPECT_GT(send(sv, normal.bytes(sv.L)).n, 0u);
}

// A request that waited in the socket's queue past its deadline is answered at once with the fallback,
// flagged STALE|DEADLINE|FALLBACK and counted; its age is in turnaround_us.
TEST(Server, StaleRequestIsFlaggedAndCounted) {
    rt_options o = Server::defaults();
    o.deadline_ms = 50;
    Server sv(o);
    ASSERT_GT(send(sv, Request(sv.L, 1).bytes(sv.L)).n, 0u);
    const auto solves = sv.c().solves;
    const auto r = send(sv, Request(sv.L, 2).bytes(sv.L), nullptr, rt_now() - 0.1);
    ASSERT_GT(r.n, 0u);
    EXPECT_EQ(r.h.flags & (NMPC_REP_STALE | NMPC_REP_DEADLINE | NMPC_REP_FALLBACK),
              NMPC_REP_STALE | NMPC_REP_DEADLINE | NMPC_REP_FALLBACK);
    EXPECT_GE(r.st.turnaround_us, 100000u);
    EXPECT_GE(r.rec.queue_s, 0.1);
    EXPECT_EQ(sv.c().stale_requests, 1u);
    EXPECT_EQ(sv.c().deadline_misses, 1u);
    EXPECT_EQ(sv.c().solves, solves);
    const auto fresh = send(sv, Request(sv.L, 3).bytes(sv.L), nullptr, rt_now() - 0.01);  // within the deadline
    ASSERT_GT(fresh.n, 0u);
    EXPECT_FALSE(fresh.h.flags & (NMPC_REP_STALE | NMPC_REP_DEADLINE));
}

// docs/protocol.md quotes no stale spec hash: every SPEC_HASH "..." in it is the generated one.
TEST(Server, ProtocolDocQuotesTheGeneratedSpecHash) {
    std::ifstream f(std::string(RT_DOCS_DIR) + "/protocol.md");
    ASSERT_TRUE(f.good());
    const std::string doc((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    const std::regex re("SPEC_HASH \"([0-9a-fA-F]{16})\"");
    for (auto it = std::sregex_iterator(doc.begin(), doc.end(), re); it != std::sregex_iterator(); ++it)
        EXPECT_EQ((*it)[1].str(), rt_server_spec_hash());
}
