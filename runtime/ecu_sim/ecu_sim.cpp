// nmpc_ecu_sim - the MicroAutoBox side on a PC (docs/runtime.md, "ECU simulator").
//
// Runs the HCCI plant simulator, sends one request per engine cycle to the runtime (real-time at the
// cycle period, or as fast as the replies come), applies the replies, measures the round trip, logs every
// cycle and injects faults on request. Ends with a summary line on stdout and a JSON summary file.
//
// ECU behaviour (what a MicroAutoBox application would do):
//  - after start and after every restart: `warmup` cycles with ENABLE clear, own open-loop input;
//  - every packet of a new session carries RESTART until the first reply of that session arrives;
//  - a reply is used only if it matches the request's session and sequence and arrives before the reply
//    timeout; without one the ECU holds its last command;
//  - after --dead-after consecutive requests without a reply the session is dead (the runtime refuses it or
//    lost it): the ECU starts a new one (nmpc_ecu in nmpc_proto.h), without a new warm-up;
//  - with --key every datagram carries the MAC tag and only tagged replies count.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "hcci_scenario.hpp"
#include "nmpc_proto.h"
#include "rt_key.h"

using namespace ecusim;

namespace {

double now_s() {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

void sleep_until(double t) {
    timespec ts;
    ts.tv_sec = static_cast<time_t>(t);
    ts.tv_nsec = static_cast<long>((t - ts.tv_sec) * 1e9);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
}

struct Options {
    std::string runtime_addr = "127.0.0.1";
    int runtime_port = 5005;
    std::string bind_addr = "127.0.0.1";
    int bind_port = 0;
    std::string foreign_addr = "127.0.0.2";
    long cycles = 1000;
    double period_ms = 80.0;
    bool fast = false;
    double reply_timeout_ms = -1;  // default: 22 real-time, 200 fast
    ScenarioConfig scenario;
    bool f32 = false;
    std::string hash;  // override of the spec hash (to test a mismatching runtime)
    double drop = 0, corrupt = 0, duplicate = 0, reorder = 0, foreign = 0, bad = 0;
    double delay_pct = 0, delay_ms = 0;
    std::vector<long> restarts;
    std::uint64_t fault_seed = 7;
    std::string log_path, summary_path;
    bool quiet = false;
    std::string key_path;
    int dead_after = 10;
};

const char* kUsage =
    "usage: nmpc_ecu_sim [options]\n"
    "  --runtime ADDR:PORT    the runtime (default 127.0.0.1:5005)\n"
    "  --bind ADDR[:PORT]     own address (default 127.0.0.1, ephemeral port)\n"
    "  --cycles N             engine cycles (default 1000)\n"
    "  --period-ms X          real-time cycle period (default 80 = 1500 rpm, 4-stroke)\n"
    "  --fast                 as fast as possible: next cycle as soon as the reply (or its timeout) is in\n"
    "  --reply-timeout-ms X   how long the ECU waits for a reply (default 22; 200 with --fast)\n"
    "  --seed N               plant noise seed (default 1)   --no-noise   --mismatch NAME\n"
    "  --warmup N             cycles with ENABLE clear after each (re)start (default 20)\n"
    "  --f32                  float32 payload (default float64)\n"
    "  --hash HEX16           spec hash to send (default: the generated one)\n"
    "  faults (percentages of cycles, seeded by --fault-seed N, default 7):\n"
    "  --drop P               the request is not sent\n"
    "  --delay P:MS           the request is sent MS ms late\n"
    "  --corrupt P            a copy with 1..4 random bytes changed is sent before the request\n"
    "  --duplicate P          the request is sent twice\n"
    "  --reorder P            the request is held back and sent after the next cycle's\n"
    "  --foreign P            a valid-looking request is sent from --foreign-addr (default 127.0.0.2)\n"
    "  --bad P                a malformed request (short, long, magic, version, format, length, crc,\n"
    "                         hash, nonfinite, range, stale, session in turn) is sent before the request\n"
    "  --restart K[,K...]     the ECU restarts at these cycles (new session, sequence from 0)\n"
    "  --dead-after N         a session without a reply for N requests is renewed (default 10)\n"
    "  --key FILE             shared key of the runtime's --key: tag requests, check replies\n"
    "  --log FILE             per-cycle CSV   --summary FILE  JSON summary   --quiet\n";

[[noreturn]] void die_usage(const std::string& msg) {
    std::fprintf(stderr, "nmpc_ecu_sim: %s\n", msg.c_str());
    std::exit(2);
}

double parse_num(const std::string& flag, const std::string& v, double lo, double hi) {
    char* end = nullptr;
    errno = 0;
    const double x = std::strtod(v.c_str(), &end);
    if (v.empty() || errno || *end || !std::isfinite(x) || x < lo || x > hi) {
        std::ostringstream s;
        s << flag << ": expected a number in " << lo << ".." << hi << ", got '" << v << "'";
        die_usage(s.str());
    }
    return x;
}

long parse_int(const std::string& flag, const std::string& v, long lo, long hi) {
    char* end = nullptr;
    errno = 0;
    const long x = std::strtol(v.c_str(), &end, 10);
    if (v.empty() || errno || *end || x < lo || x > hi) {
        std::ostringstream s;
        s << flag << ": expected an integer in " << lo << ".." << hi << ", got '" << v << "'";
        die_usage(s.str());
    }
    return x;
}

void parse_hostport(const std::string& flag, const std::string& v, std::string& host, int& port, bool port_required) {
    const auto c = v.rfind(':');
    std::string h = c == std::string::npos ? v : v.substr(0, c);
    in_addr a{};
    if (inet_pton(AF_INET, h.c_str(), &a) != 1) die_usage(flag + ": expected an IPv4 ADDR[:PORT], got '" + v + "'");
    host = h;
    if (c != std::string::npos)
        port = static_cast<int>(parse_int(flag, v.substr(c + 1), 0, 65535));
    else if (port_required)
        die_usage(flag + ": expected ADDR:PORT, got '" + v + "'");
}

Options parse(int argc, char** argv) {
    Options o;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i], v;
        const auto eq = a.find('=');
        bool has_v = false;
        if (eq != std::string::npos) {
            v = a.substr(eq + 1);
            a = a.substr(0, eq);
            has_v = true;
        }
        auto val = [&]() -> std::string {
            if (has_v) return v;
            if (i + 1 >= argc) die_usage(a + ": missing value");
            return argv[++i];
        };
        if (a == "--help") {
            std::fputs(kUsage, stdout);
            std::exit(0);
        } else if (a == "--runtime") parse_hostport(a, val(), o.runtime_addr, o.runtime_port, true);
        else if (a == "--bind") parse_hostport(a, val(), o.bind_addr, o.bind_port, false);
        else if (a == "--foreign-addr") { int dummy = 0; parse_hostport(a, val(), o.foreign_addr, dummy, false); }
        else if (a == "--cycles") o.cycles = parse_int(a, val(), 1, 1000000000L);
        else if (a == "--period-ms") o.period_ms = parse_num(a, val(), 0.1, 10000);
        else if (a == "--fast") o.fast = true;
        else if (a == "--reply-timeout-ms") o.reply_timeout_ms = parse_num(a, val(), 0.01, 60000);
        else if (a == "--seed") o.scenario.seed = static_cast<std::uint64_t>(parse_int(a, val(), 0, 2147483647L));
        else if (a == "--no-noise") o.scenario.noise = false;
        else if (a == "--mismatch") {
            o.scenario.mismatch = val();
            try {
                hcci::apply_mismatch(o.scenario.mismatch);
            } catch (const std::exception& e) {
                die_usage(std::string("--mismatch: ") + e.what());
            }
        } else if (a == "--warmup") o.scenario.warmup = static_cast<int>(parse_int(a, val(), 0, 1000000));
        else if (a == "--f32") o.f32 = true;
        else if (a == "--hash") {
            o.hash = val();
            std::uint64_t h;
            if (nmpc_parse_hash(o.hash.c_str(), &h)) die_usage("--hash: expected 16 hex digits, got '" + o.hash + "'");
        } else if (a == "--drop") o.drop = parse_num(a, val(), 0, 100);
        else if (a == "--corrupt") o.corrupt = parse_num(a, val(), 0, 100);
        else if (a == "--duplicate") o.duplicate = parse_num(a, val(), 0, 100);
        else if (a == "--reorder") o.reorder = parse_num(a, val(), 0, 100);
        else if (a == "--foreign") o.foreign = parse_num(a, val(), 0, 100);
        else if (a == "--bad") o.bad = parse_num(a, val(), 0, 100);
        else if (a == "--delay") {
            const std::string s = val();
            const auto c = s.find(':');
            if (c == std::string::npos) die_usage("--delay: expected PERCENT:MS, got '" + s + "'");
            o.delay_pct = parse_num(a, s.substr(0, c), 0, 100);
            o.delay_ms = parse_num(a, s.substr(c + 1), 0, 60000);
        } else if (a == "--restart") {
            std::stringstream ss(val());
            std::string item;
            while (std::getline(ss, item, ',')) o.restarts.push_back(parse_int(a, item, 1, 1000000000L));
        } else if (a == "--fault-seed") o.fault_seed = static_cast<std::uint64_t>(parse_int(a, val(), 0, 2147483647L));
        else if (a == "--log") o.log_path = val();
        else if (a == "--summary") o.summary_path = val();
        else if (a == "--quiet") o.quiet = true;
        else if (a == "--key") o.key_path = val();
        else if (a == "--dead-after") o.dead_after = static_cast<int>(parse_int(a, val(), 1, 1000000));
        else die_usage(a + ": unknown option (see --help)");
    }
    if (o.reply_timeout_ms < 0) o.reply_timeout_ms = o.fast ? 200.0 : 22.0;
    if (o.reorder > 0 && o.drop + o.reorder > 100) die_usage("--drop + --reorder: more than 100 %");
    return o;
}

int udp_socket(const std::string& addr, int port, const char* what) {
    const int fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) {
        std::fprintf(stderr, "nmpc_ecu_sim: socket: %s\n", std::strerror(errno));
        std::exit(1);
    }
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    inet_pton(AF_INET, addr.c_str(), &a.sin_addr);
    if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
        std::fprintf(stderr, "nmpc_ecu_sim: bind %s %s:%d: %s\n", what, addr.c_str(), port, std::strerror(errno));
        std::exit(1);
    }
    int buf = 1 << 20;
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &buf, sizeof buf);
    return fd;
}

struct Packet {
    std::vector<uint8_t> bytes;
    uint32_t session = 0, seq = 0;
};

const char* const kBadKinds[] = {"short", "long", "magic", "version", "format", "length",
                                 "crc",   "hash", "nonfinite", "range", "stale", "session"};
constexpr int kNumBad = sizeof kBadKinds / sizeof kBadKinds[0];

double percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const double r = p / 100.0 * (v.size() - 1);
    const size_t i = static_cast<size_t>(r);
    const double f = r - i;
    return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

}  // namespace

int main(int argc, char** argv) {
    const Options o = parse(argc, argv);
    Scenario sc(o.scenario);

    nmpc_layout L{};
    L.ny = NY;
    L.nu = NU;
    L.n_ref = NREF;
    nmpc_parse_hash(NMPC_UP(SPEC_HASH), &L.spec_hash);
    nmpc_layout Lsend = L;
    if (!o.hash.empty()) nmpc_parse_hash(o.hash.c_str(), &Lsend.spec_hash);
    nmpc_layout Lbadhash = Lsend;
    Lbadhash.spec_hash ^= 0x1ull;
    const unsigned fmt = o.f32 ? NMPC_FMT_F32 : NMPC_FMT_F64;

    rt_key key{};
    const bool keyed = !o.key_path.empty();
    if (keyed) {
        char err[600];
        if (rt_key_load(&key, o.key_path.c_str(), err, sizeof err) != 0) die_usage(std::string("--") + err);
    }
    const int fd = udp_socket(o.bind_addr, o.bind_port, "--bind");
    int foreign_fd = -1;
    if (o.foreign > 0) foreign_fd = udp_socket(o.foreign_addr, 0, "--foreign-addr");
    sockaddr_in rt{};
    rt.sin_family = AF_INET;
    rt.sin_port = htons(static_cast<uint16_t>(o.runtime_port));
    inet_pton(AF_INET, o.runtime_addr.c_str(), &rt.sin_addr);
    auto send_to_rt = [&](int sock, std::vector<uint8_t> b) {
        if (keyed) {
            const size_t n = b.size();
            b.resize(n + NMPC_PROTO_TAG_SIZE);
            nmpc_tag_append(b.data(), n, b.size(), rt_key_mac, &key);
        }
        if (sendto(sock, b.data(), b.size(), 0, reinterpret_cast<sockaddr*>(&rt), sizeof rt) < 0 && !o.quiet)
            std::fprintf(stderr, "nmpc_ecu_sim: sendto: %s\n", std::strerror(errno));
    };

    FILE* log = nullptr;
    if (!o.log_path.empty()) {
        log = std::fopen(o.log_path.c_str(), "w");
        if (!log) die_usage("--log " + o.log_path + ": cannot open: " + std::strerror(errno));
        std::fprintf(log, "k,t_s,session,seq,enabled,processed,session_start,reply,rep_flags,status,sqp_iterations,"
                          "qp_iterations,solve_us,turnaround_us,rtt_us");
        for (int j = 0; j < NY; ++j) std::fprintf(log, ",y%d", j);
        for (int j = 0; j < NU; ++j) std::fprintf(log, ",u_applied%d", j);
        for (int j = 0; j < NU; ++j) std::fprintf(log, ",u_reply%d", j);
        for (int j = 0; j < NU; ++j) std::fprintf(log, ",u_cmd%d", j);
        std::fprintf(log, "\n");
    }

    std::mt19937_64 frng(o.fault_seed);
    auto chance = [&](double pct) {
        const double u = (frng() >> 11) * (1.0 / 9007199254740992.0) * 100.0;
        return pct > 0 && u < pct;
    };

    // counters
    long sent = 0, replies = 0, missing = 0, late = 0, bad_replies = 0, fallbacks = 0, deadline_flags = 0,
         solver_fail = 0, disabled_replies = 0, busy_flags = 0, stale_flags = 0, recoveries = 0;
    long n_drop = 0, n_delay = 0, n_corrupt = 0, n_dup = 0, n_reorder = 0, n_foreign = 0, n_restart = 0, n_processed = 0;
    long bad_count[kNumBad] = {0};
    long expect_stale = 0, expect_session = 0;
    int bad_rot = 0;
    uint32_t runtime_dropped = 0;
    std::vector<double> rtts;
    rtts.reserve(static_cast<size_t>(o.cycles));
    double sq_err[NY] = {0};
    long n_err = 0;

    // session ids: new at every start (time and pid), independent of the fault stream
    std::mt19937_64 srng(static_cast<std::uint64_t>(now_s() * 1e9) ^ (static_cast<std::uint64_t>(getpid()) << 32));
    nmpc_ecu ecu;  // session, sequence, RESTART until the first reply, dead-session detection
    nmpc_ecu_init(&ecu, static_cast<uint32_t>(srng()), static_cast<unsigned>(o.dead_after));
    auto new_session_id = [&]() {
        uint32_t s2;
        do s2 = static_cast<uint32_t>(srng()); while (s2 == ecu.session);
        return s2;
    };
    bool session_started = false; // a packet of this session reached the runtime in order
    long session_start_k = 0;
    Packet held;                  // reordered packet waiting for the next cycle
    bool holding = false;
    Packet last_processed;
    bool have_last_processed = false;

    double u_cmd[NU];
    sc.open_loop_input(u_cmd);
    const double t0 = now_s();
    double y[NY], ua[NU], yref[NREF * NY];
    std::vector<uint8_t> rbuf(2048);

    for (long k = 0; k < o.cycles; ++k) {
        if (!o.fast) sleep_until(t0 + k * o.period_ms * 1e-3);
        const double t_cycle = now_s();
        if (std::find(o.restarts.begin(), o.restarts.end(), k) != o.restarts.end()) {
            const unsigned long renewals = ecu.renewals;
            nmpc_ecu_renew(&ecu, new_session_id());
            ecu.renewals = renewals;  // a restart, not a recovery
            session_started = false;
            session_start_k = k;
            ++n_restart;
            sc.open_loop_input(u_cmd);
        }
        sc.step(u_cmd, y, ua);
        const bool enabled = k - session_start_k >= o.scenario.warmup;
        if (enabled && k > o.scenario.warmup) {
            double r[NY];
            sc.reference(k, r);
            for (int j = 0; j < NY; ++j) sq_err[j] += (y[j] - r[j]) * (y[j] - r[j]);
            ++n_err;
        }
        sc.horizon_reference(k, yref);

        nmpc_header h{};
        h.format = static_cast<uint8_t>(fmt);
        h.cycle = static_cast<uint32_t>(k);
        h.flags = static_cast<uint16_t>(enabled ? NMPC_REQ_ENABLE : 0u);
        const bool restart_pending = ecu.restart_pending != 0;
        nmpc_ecu_request(&ecu, &h);
        const uint32_t session = ecu.session;
        Packet P;
        P.session = h.session;
        P.seq = h.seq;
        P.bytes.resize(NMPC_PROTO_MAX_DATAGRAM);
        P.bytes.resize(nmpc_pack_request(&Lsend, &h, y, ua, yref, P.bytes.data(), P.bytes.size()));

        // ---- extra bad packets first: none of them may change anything ----
        // (only once the runtime has a session: before that it accepts any session's first packet)
        if (have_last_processed && chance(o.corrupt)) {
            std::vector<uint8_t> c = P.bytes;
            const int nflip = 1 + static_cast<int>(frng() % 4);
            for (int f = 0; f < nflip; ++f) c[frng() % c.size()] ^= static_cast<uint8_t>(1 + frng() % 255);
            if (c == P.bytes) c[0] ^= 0x55;
            send_to_rt(fd, c);
            ++n_corrupt;
        }
        if (have_last_processed && chance(o.bad)) {
            const int kind = bad_rot++ % kNumBad;
            const std::string name = kBadKinds[kind];
            std::vector<uint8_t> b = P.bytes;
            auto refresh_crc = [&b]() {
                const uint32_t c = nmpc_crc32(b.data(), b.size() - 4);
                for (int i = 0; i < 4; ++i) b[b.size() - 4 + i] = static_cast<uint8_t>(c >> (8 * i));
            };
            auto repack = [&](const nmpc_layout& lay, const nmpc_header& hh, const double* yy, const double* uu) {
                b.assign(NMPC_PROTO_MAX_DATAGRAM, 0);
                b.resize(nmpc_pack_request(&lay, &hh, yy, uu, yref, b.data(), b.size()));
            };
            if (name == "short") b.resize(b.size() - 1);
            else if (name == "long") b.push_back(0);
            else if (name == "magic") b[0] ^= 0xFF;
            else if (name == "version") { b[4] = 2; refresh_crc(); }
            else if (name == "format") { b[7] = 1; refresh_crc(); }
            else if (name == "length") { b[30] = static_cast<uint8_t>(b[30] + 1); refresh_crc(); }
            else if (name == "crc") b.back() ^= 0x01;
            else if (name == "hash") repack(Lbadhash, h, y, ua);
            else if (name == "nonfinite") { double y2[NY]; std::copy(y, y + NY, y2); y2[0] = NAN; repack(Lsend, h, y2, ua); }
            else if (name == "range") { double u2[NU]; std::copy(ua, ua + NU, u2); u2[0] = sc.u_upper(0) + 1.0; repack(Lsend, h, y, u2); }
            else if (name == "stale") b = last_processed.bytes;
            else if (name == "session") { nmpc_header h2 = h; h2.session = session ^ 0xA5A5A5A5u; h2.flags &= static_cast<uint16_t>(~NMPC_REQ_RESTART); repack(Lsend, h2, y, ua); }
            send_to_rt(fd, b);
            ++bad_count[kind];
        }
        if (foreign_fd >= 0 && have_last_processed && chance(o.foreign)) {
            nmpc_header h2 = h;
            h2.seq += 1000;
            std::vector<uint8_t> b(NMPC_PROTO_MAX_DATAGRAM);
            double u2[NU];
            for (int j = 0; j < NU; ++j) u2[j] = sc.u_lower(j);
            b.resize(nmpc_pack_request(&Lsend, &h2, y, u2, yref, b.data(), b.size()));
            send_to_rt(foreign_fd, b);
            ++n_foreign;
        }

        // ---- the request itself ----
        const bool exempt = restart_pending || holding;  // keep restart packets and reorder pairs simple
        bool processed = false, session_start = false;
        const double t_send = now_s();
        if (!exempt && chance(o.drop)) {
            ++n_drop;
        } else if (!exempt && k + 1 < o.cycles && chance(o.reorder)) {
            held = P;
            holding = true;
            ++n_reorder;
        } else {
            if (chance(o.delay_pct)) {
                ++n_delay;
                sleep_until(now_s() + o.delay_ms * 1e-3);
            }
            send_to_rt(fd, P.bytes);
            ++sent;
            processed = true;
            if (chance(o.duplicate)) {
                send_to_rt(fd, P.bytes);
                ++n_dup;
                ++expect_stale;
            }
            if (holding) {  // the held packet of the last cycle now arrives after this one
                send_to_rt(fd, held.bytes);
                ++sent;
                if (held.session == session) ++expect_stale; else ++expect_session;
                holding = false;
            }
        }
        if (processed) {
            ++n_processed;
            last_processed = P;
            have_last_processed = true;
            if (!session_started) {
                session_start = true;
                session_started = true;
            }
        }

        // ---- wait for the reply ----
        bool got = false;
        nmpc_header rh{};
        nmpc_reply_stats rs{};
        double u_reply[NU];
        for (int j = 0; j < NU; ++j) u_reply[j] = NAN;
        double rtt = NAN;
        const double t_end = t_send + o.reply_timeout_ms * 1e-3;
        while (processed && !got) {
            const double left = t_end - now_s();
            if (left <= 0) break;
            pollfd p{fd, POLLIN, 0};
            const int pr = poll(&p, 1, std::max(1, static_cast<int>(std::ceil(left * 1e3))));
            if (pr <= 0) continue;
            const ssize_t n = recv(fd, rbuf.data(), rbuf.size(), 0);
            const double t_rx = now_s();
            if (n < 0) continue;
            nmpc_header hh{};
            nmpc_reply_stats ss{};
            double uu[NU];
            size_t len = static_cast<size_t>(n);
            if (keyed) len = nmpc_tag_check(rbuf.data(), len, rt_key_mac, &key);
            if (len == 0 || nmpc_unpack_reply(&Lsend, rbuf.data(), len, &hh, uu, &ss) != NMPC_OK) {
                ++bad_replies;
                continue;
            }
            if (hh.session != P.session || hh.seq != P.seq || !nmpc_ecu_reply(&ecu, &hh)) {
                ++late;
                continue;
            }
            got = true;
            rh = hh;
            rs = ss;
            std::copy(uu, uu + NU, u_reply);
            rtt = t_rx - t_send;
        }
        if (got) {
            ++replies;
            rtts.push_back(rtt);
            runtime_dropped = rs.dropped_total;
            if (rh.flags & NMPC_REP_FALLBACK) ++fallbacks;
            if (rh.flags & NMPC_REP_DEADLINE) ++deadline_flags;
            if (rh.flags & NMPC_REP_SOLVER_FAIL) ++solver_fail;
            if (rh.flags & NMPC_REP_DISABLED) ++disabled_replies;
            if (rh.flags & NMPC_REP_BUSY) ++busy_flags;
            if (rh.flags & NMPC_REP_STALE) ++stale_flags;
        } else if (processed) {
            ++missing;
        }
        if (!processed) ecu.outstanding = 0;  // not sent (dropped or held back): not a missed reply
        if (nmpc_ecu_cycle_end(&ecu)) {
            nmpc_ecu_renew(&ecu, new_session_id());
            session_started = false;
            ++recoveries;
        }
        // the ECU's input for the next cycle
        if (!enabled) sc.open_loop_input(u_cmd);
        else if (got && !(rh.flags & NMPC_REP_DISABLED)) std::copy(u_reply, u_reply + NU, u_cmd);
        // else: hold the last command

        if (log) {
            std::fprintf(log, "%ld,%.6f,%u,%u,%d,%d,%d,%d,%u,%d,%u,%u,%u,%u,%.1f", k, t_cycle - t0, P.session, P.seq,
                         enabled, processed, session_start, got, got ? rh.flags : 0u, got ? rs.solver_status : -1,
                         rs.sqp_iterations, rs.qp_iterations, rs.solve_time_us, rs.turnaround_us,
                         got ? rtt * 1e6 : -1.0);
            for (double v : y) std::fprintf(log, ",%.17g", v);
            for (double v : ua) std::fprintf(log, ",%.17g", v);
            for (double v : u_reply) std::fprintf(log, ",%.17g", v);
            for (double v : u_cmd) std::fprintf(log, ",%.17g", v);
            std::fprintf(log, "\n");
        }
    }
    if (log) std::fclose(log);

    long bad_total = 0;
    for (long c : bad_count) bad_total += c;
    expect_stale += bad_count[10];
    expect_session += bad_count[11];
    const long expected_drops = n_corrupt + bad_total + n_foreign + n_dup + n_reorder;
    const double worst = rtts.empty() ? 0 : *std::max_element(rtts.begin(), rtts.end());
    double mean = 0;
    for (double r : rtts) mean += r;
    mean = rtts.empty() ? 0 : mean / rtts.size();
    double rmse[NY];
    for (int j = 0; j < NY; ++j) rmse[j] = n_err ? std::sqrt(sq_err[j] / n_err) : 0;

    char line[1024];
    std::snprintf(line, sizeof line,
                  "cycles=%ld processed=%ld replies=%ld missing=%ld late=%ld bad_replies=%ld fallbacks=%ld "
                  "deadline=%ld solver_fail=%ld disabled=%ld rtt_ms_p50=%.3f rtt_ms_p99=%.3f rtt_ms_max=%.3f "
                  "rmse_imep=%.4f rmse_ca50=%.4f injected_drops_expected=%ld runtime_dropped_reported=%u "
                  "recoveries=%ld",
                  o.cycles, n_processed, replies, missing, late, bad_replies, fallbacks, deadline_flags, solver_fail,
                  disabled_replies, 1e3 * percentile(rtts, 50), 1e3 * percentile(rtts, 99), 1e3 * worst, rmse[0],
                  rmse[1], expected_drops, runtime_dropped, recoveries);
    std::printf("nmpc_ecu_sim: summary %s\n", line);

    if (!o.summary_path.empty()) {
        FILE* f = std::fopen(o.summary_path.c_str(), "w");
        if (!f) {
            std::fprintf(stderr, "nmpc_ecu_sim: --summary %s: cannot open: %s\n", o.summary_path.c_str(), std::strerror(errno));
            return 1;
        }
        std::fprintf(f, "{\n  \"spec_hash\": \"%s\",\n  \"payload\": \"%s\",\n  \"mode\": \"%s\",\n", NMPC_UP(SPEC_HASH),
                     o.f32 ? "f32" : "f64", o.fast ? "fast" : "real-time");
        std::fprintf(f, "  \"period_ms\": %.3f,\n  \"reply_timeout_ms\": %.3f,\n", o.period_ms, o.reply_timeout_ms);
        std::fprintf(f, "  \"cycles\": %ld,\n  \"requests_sent\": %ld,\n  \"processed\": %ld,\n  \"replies\": %ld,\n",
                     o.cycles, sent, n_processed, replies);
        std::fprintf(f, "  \"missing_replies\": %ld,\n  \"late_replies\": %ld,\n  \"bad_replies\": %ld,\n", missing, late,
                     bad_replies);
        std::fprintf(f, "  \"fallbacks\": %ld,\n  \"deadline_flags\": %ld,\n  \"solver_failure_flags\": %ld,\n"
                        "  \"busy_flags\": %ld,\n  \"stale_flags\": %ld,\n  \"disabled_replies\": %ld,\n"
                        "  \"recoveries\": %ld,\n",
                     fallbacks, deadline_flags, solver_fail, busy_flags, stale_flags, disabled_replies, recoveries);
        std::fprintf(f, "  \"rtt_ms\": {\"p50\": %.4f, \"p99\": %.4f, \"max\": %.4f, \"mean\": %.4f},\n",
                     1e3 * percentile(rtts, 50), 1e3 * percentile(rtts, 99), 1e3 * worst, 1e3 * mean);
        std::fprintf(f, "  \"worst_round_trip_ms\": %.4f,\n", 1e3 * worst);
        std::fprintf(f, "  \"tracking_rmse\": {");
        bool first = true;
        static const char* const names[NY] = {"imep", "ca50", "nox", "mprr"};
        for (int j = 0; j < NY; ++j)
            if (sc.tracked(j)) {
                std::fprintf(f, "%s\"%s\": %.6f", first ? "" : ", ", names[j], rmse[j]);
                first = false;
            }
        std::fprintf(f, "},\n  \"injected\": {\"drop\": %ld, \"delay\": %ld, \"corrupt\": %ld, \"duplicate\": %ld, "
                        "\"reorder\": %ld, \"foreign\": %ld, \"restart\": %ld",
                     n_drop, n_delay, n_corrupt, n_dup, n_reorder, n_foreign, n_restart);
        for (int i = 0; i < kNumBad; ++i) std::fprintf(f, ", \"bad_%s\": %ld", kBadKinds[i], bad_count[i]);
        std::fprintf(f, "},\n  \"expected_runtime_drops\": %ld,\n  \"expected_stale\": %ld,\n  \"expected_session\": %ld,\n",
                     expected_drops, expect_stale, expect_session);
        std::fprintf(f, "  \"runtime_dropped_reported\": %u\n}\n", runtime_dropped);
        std::fclose(f);
    }
    close(fd);
    if (foreign_fd >= 0) close(foreign_fd);
    return 0;
}
