// End to end over UDP on 127.0.0.1: nmpc_runtime_<spec> and nmpc_ecu_sim as separate processes.
//  - fault-free: every cycle answered, controls bit-identical to the in-process closed loop;
//  - fault injection: every bad packet counted under its reason, the controller state never touched by one
//    (the run is reproduced exactly in-process from the events of the ECU's log);
//  - wrong network, deadline overrun, signals, command-line errors, real-time options, bounded memory.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "inprocess_loop.hpp"
#include "nmpc_proto.h"
#include "rt_key.h"
#include "rt_server.h"

namespace {

const std::string kTmp = RT_TEST_TMP;

std::string slurp(const std::string& path) {
    std::ifstream f(path);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}

struct Proc {
    pid_t pid = -1;
    std::string out, err;
};

Proc spawn(const std::vector<std::string>& args, const std::string& tag) {
    Proc p;
    p.out = kTmp + "/" + tag + ".out";
    p.err = kTmp + "/" + tag + ".err";
    p.pid = fork();
    if (p.pid == 0) {
        const int o = open(p.out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        const int e = open(p.err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        dup2(o, 1);
        dup2(e, 2);
        std::vector<char*> argv;
        for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
        argv.push_back(nullptr);
        execv(argv[0], argv.data());
        _exit(127);
    }
    return p;
}

int wait_exit(const Proc& p, int timeout_s = 240) {
    int status = 0;
    for (int i = 0; i < timeout_s * 100; ++i) {
        const pid_t r = waitpid(p.pid, &status, WNOHANG);
        if (r == p.pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill(p.pid, SIGKILL);
    waitpid(p.pid, &status, 0);
    return -1;
}

int run(const std::vector<std::string>& args, const std::string& tag) { return wait_exit(spawn(args, tag)); }

// A UDP port of 127.0.0.1 that is free now (for the ECU simulator's pinned source port).
int free_udp_port() {
    const int fd = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    socklen_t len = sizeof a;
    if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0)
        return 0;
    close(fd);
    return ntohs(a.sin_port);
}

// The runtime with the ECU pinned to 127.0.0.1:ecu_port (the recommended configuration; pin = false:
// --ecu 127.0.0.1, any port).
struct Runtime {
    Proc p;
    int port = 0;
    int ecu_port = 0;
    Runtime(const std::string& tag, std::vector<std::string> extra, bool pin = true) {
        const std::string pf = kTmp + "/" + tag + ".port";
        std::remove(pf.c_str());
        ecu_port = pin ? free_udp_port() : 0;
        std::vector<std::string> args = {RT_RUNTIME_BIN, "--bind", "127.0.0.1", "--port", "0", "--port-file", pf,
                                         "--ecu", pin ? "127.0.0.1:" + std::to_string(ecu_port) : "127.0.0.1"};
        args.insert(args.end(), extra.begin(), extra.end());
        p = spawn(args, tag + "_runtime");
        for (int i = 0; i < 1000 && port == 0; ++i) {
            std::ifstream f(pf);
            if (!(f >> port)) port = 0;
            if (!port) std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }
    // SIGTERM (or SIGINT), then the final statistics line as key=value
    std::map<std::string, std::string> stop(int sig = SIGTERM, int* exit_code = nullptr) {
        kill(p.pid, sig);
        const int rc = wait_exit(p, 30);
        if (exit_code) *exit_code = rc;
        std::map<std::string, std::string> kv;
        const std::string out = slurp(p.out);
        const auto pos = out.find("nmpc_runtime: final ");
        if (pos == std::string::npos) return kv;
        std::istringstream s(out.substr(pos + 20));
        std::string tok;
        while (s >> tok) {
            const auto eq = tok.find('=');
            if (eq != std::string::npos) kv[tok.substr(0, eq)] = tok.substr(eq + 1);
        }
        return kv;
    }
    long rss_kb() const {
        std::ifstream f("/proc/" + std::to_string(p.pid) + "/status");
        std::string line;
        while (std::getline(f, line))
            if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
        return -1;
    }
};

// tiny JSON reader for the flat numbers of the ECU summary: "key": number
std::map<std::string, double> summary_numbers(const std::string& path) {
    std::map<std::string, double> m;
    const std::string s = slurp(path);
    const std::regex re("\"([a-z0-9_]+)\": (-?[0-9.eE+-]+)");
    for (auto it = std::sregex_iterator(s.begin(), s.end(), re); it != std::sregex_iterator(); ++it)
        m[(*it)[1]] = std::stod((*it)[2]);
    return m;
}

std::vector<std::string> sim_args(const Runtime& rt, const std::string& tag, std::vector<std::string> extra) {
    const std::string bind = rt.ecu_port ? "127.0.0.1:" + std::to_string(rt.ecu_port) : "127.0.0.1";
    std::vector<std::string> a = {RT_ECU_SIM_BIN, "--runtime", "127.0.0.1:" + std::to_string(rt.port), "--bind", bind,
                                  "--log", kTmp + "/" + tag + "_ecu.csv", "--summary", kTmp + "/" + tag + "_ecu.json",
                                  "--quiet"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
}

long num(const std::map<std::string, std::string>& kv, const std::string& k) {
    const auto it = kv.find(k);
    return it == kv.end() ? -1 : std::stol(it->second);
}

// Replays the ECU's log in-process and compares every transferred control bit for bit.
struct Equality {
    long cycles = 0, replies_compared = 0, mismatches = 0;
};
Equality compare_with_inprocess(const std::string& tag, rtloop::LoopConfig cfg, const std::vector<long>& restarts = {}) {
    const auto log = rtloop::read_sim_log(kTmp + "/" + tag + "_ecu.csv");
    rtloop::Events ev;
    ev.restarts = restarts;
    for (size_t k = 0; k < log.rows.size(); ++k) {
        ev.processed.push_back(log.num(k, "processed") != 0);
        ev.session_start.push_back(log.num(k, "session_start") != 0);
        ev.reply.push_back(log.num(k, "reply") != 0);
    }
    cfg.cycles = static_cast<long>(log.rows.size());
    const auto ref = rtloop::run(cfg, &ev);
    Equality e;
    e.cycles = cfg.cycles;
    for (size_t k = 0; k < log.rows.size(); ++k) {
        for (int j = 0; j < rtloop::NU; ++j) {
            const double cmd = log.num(k, "u_cmd" + std::to_string(j));
            if (cmd != ref[k].u_cmd[j]) {
                if (e.mismatches++ < 5)
                    ADD_FAILURE() << tag << " cycle " << k << " u_cmd" << j << ": udp " << cmd << " in-process "
                                  << ref[k].u_cmd[j];
            }
            if (ev.reply[k]) {
                const double r = log.num(k, "u_reply" + std::to_string(j));
                ++e.replies_compared;
                if (r != ref[k].u_reply[j] && e.mismatches++ < 5)
                    ADD_FAILURE() << tag << " cycle " << k << " u_reply" << j << ": udp " << r << " in-process "
                                  << ref[k].u_reply[j];
            }
        }
        for (int j = 0; j < rtloop::NY; ++j)
            if (log.num(k, "y" + std::to_string(j)) != (cfg.f32 ? static_cast<double>(static_cast<float>(ref[k].y[j])) : ref[k].y[j]) &&
                !cfg.f32 && e.mismatches++ < 5)
                ADD_FAILURE() << tag << " cycle " << k << " y" << j;
    }
    return e;
}

}  // namespace

TEST(Loopback, ThousandCyclesAnsweredAndEqualToTheInProcessLoop) {
    std::remove((kTmp + "/loop1200_runtime.csv").c_str());  // the log appends
    Runtime rt("loop1200", {"--deadline-ms", "2000", "--log", kTmp + "/loop1200_runtime.csv"});
    ASSERT_GT(rt.port, 0) << slurp(rt.p.err);
    ASSERT_EQ(run(sim_args(rt, "loop1200", {"--fast", "--cycles", "1200", "--reply-timeout-ms", "1000"}), "loop1200_ecu"), 0);
    const auto kv = rt.stop();
    const auto s = summary_numbers(kTmp + "/loop1200_ecu.json");
    EXPECT_EQ(s.at("replies"), 1200);
    EXPECT_EQ(s.at("missing_replies"), 0);
    EXPECT_EQ(s.at("fallbacks"), 0);
    EXPECT_EQ(num(kv, "accepted"), 1200);
    EXPECT_EQ(num(kv, "replies"), 1200);
    EXPECT_EQ(num(kv, "dropped"), 0);
    const auto e = compare_with_inprocess("loop1200", rtloop::LoopConfig{});
    EXPECT_EQ(e.mismatches, 0);
    EXPECT_EQ(e.replies_compared, 1200L * rtloop::NU);
    // the runtime's own log has one line per datagram
    const std::string csv = slurp(kTmp + "/loop1200_runtime.csv");
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1201);
    std::printf("[ loopback ] 1200 cycles: round trip p50 %.3f ms, p99 %.3f ms, max %.3f ms; runtime solve mean %s us, "
                "max %s us; tracking RMSE imep %.3f bar\n",
                s.at("p50"), s.at("p99"), s.at("max"), kv.at("solve_us_mean").c_str(), kv.at("solve_us_max").c_str(),
                s.count("imep") ? s.at("imep") : -1.0);
}

TEST(Loopback, Float32PayloadEqualsTheRoundedInProcessLoop) {
    Runtime rt("f32", {"--deadline-ms", "2000", "--payload", "f32"});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "f32", {"--fast", "--cycles", "300", "--f32", "--reply-timeout-ms", "1000"}), "f32_ecu"), 0);
    const auto kv = rt.stop();
    EXPECT_EQ(num(kv, "replies"), 300);
    rtloop::LoopConfig c;
    c.f32 = true;
    EXPECT_EQ(compare_with_inprocess("f32", c).mismatches, 0);
}

TEST(Loopback, RealTimeIterationModeEqualsTheInProcessLoop) {
    Runtime rt("rti", {"--deadline-ms", "2000", "--mode", "rti"});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "rti", {"--fast", "--cycles", "300", "--reply-timeout-ms", "1000"}), "rti_ecu"), 0);
    const auto kv = rt.stop();
    EXPECT_EQ(num(kv, "replies"), 300);
    rtloop::LoopConfig c;
    c.mode = 1;
    EXPECT_EQ(compare_with_inprocess("rti", c).mismatches, 0);
}

TEST(Loopback, RealTimePacingAtTheCyclePeriod) {
    Runtime rt("paced", {});
    ASSERT_GT(rt.port, 0);
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_EQ(run(sim_args(rt, "paced", {"--cycles", "60", "--period-ms", "10"}), "paced_ecu"), 0);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const auto kv = rt.stop();
    EXPECT_GE(dt, 0.59);
    const auto s = summary_numbers(kTmp + "/paced_ecu.json");
    EXPECT_EQ(num(kv, "replies"), 60);
    EXPECT_GE(s.at("replies"), 58);  // the 22 ms reply deadline of the ECU applies in real-time mode
}

// Extra bad packets only (every good request still arrives in order): the runtime counts each one under its
// reason and the run is bit-identical to the fault-free in-process loop.
TEST(Faults, BadPacketsAreCountedAndNeverChangeTheControllerState) {
    Runtime rt("extras", {"--deadline-ms", "2000"});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "extras", {"--fast", "--cycles", "1000", "--reply-timeout-ms", "1000", "--corrupt", "10",
                                               "--bad", "15", "--foreign", "5", "--duplicate", "10"}),
                  "extras_ecu"),
              0);
    const auto kv = rt.stop();
    const auto s = summary_numbers(kTmp + "/extras_ecu.json");
    ASSERT_FALSE(kv.empty()) << "no final statistics line";
    EXPECT_GT(s.at("corrupt"), 50);
    EXPECT_GT(s.at("bad_crc"), 5);
    EXPECT_GT(s.at("foreign"), 20);
    EXPECT_GT(s.at("duplicate"), 50);
    // foreign datagrams (from 127.0.0.2) never reach user space: the socket filter drops and counts them
    EXPECT_EQ(num(kv, "dropped") + num(kv, "kernel_drops"), static_cast<long>(s.at("expected_runtime_drops")));
    EXPECT_EQ(s.at("runtime_dropped_reported"), s.at("expected_runtime_drops"));
    EXPECT_EQ(num(kv, "drop_foreign"), 0);
    EXPECT_EQ(num(kv, "kernel_drops"), static_cast<long>(s.at("foreign")));
    EXPECT_EQ(num(kv, "drop_stale"), static_cast<long>(s.at("expected_stale")));
    EXPECT_EQ(num(kv, "drop_session"), static_cast<long>(s.at("expected_session")));
    for (const char* k : {"short", "long", "hash", "nonfinite", "range"})
        EXPECT_EQ(num(kv, std::string("drop_") + k), static_cast<long>(s.at(std::string("bad_") + k))) << k;
    long header_and_crc = 0, injected = static_cast<long>(s.at("corrupt"));
    for (const char* k : {"magic", "version", "format", "length", "crc"}) {
        header_and_crc += num(kv, std::string("drop_") + k);
        injected += static_cast<long>(s.at(std::string("bad_") + k));
    }
    EXPECT_EQ(header_and_crc, injected);
    EXPECT_EQ(num(kv, "accepted"), 1000);
    EXPECT_EQ(s.at("replies"), 1000);
    const auto e = compare_with_inprocess("extras", rtloop::LoopConfig{});
    EXPECT_EQ(e.mismatches, 0);
    std::printf("[ faults   ] %ld datagrams dropped and counted, %ld cycles bit-identical to the fault-free loop\n",
                num(kv, "dropped"), e.cycles);
}

// 10 % loss, reordering, delays past the ECU's reply timeout, duplicates, corruption and two ECU restarts:
// the runtime keeps running, answers every request that reaches it in order, and the run is reproduced
// bit for bit in-process from the ECU's events.
TEST(Faults, LossReorderDelayAndRestartsAreSurvived) {
    Runtime rt("lossy", {"--deadline-ms", "2000"});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "lossy", {"--fast", "--cycles", "1000", "--reply-timeout-ms", "30", "--drop", "10",
                                              "--reorder", "3", "--delay", "2:45", "--duplicate", "3", "--corrupt", "3",
                                              "--restart", "400,700"}),
                  "lossy_ecu"),
              0);
    const auto kv = rt.stop();
    const auto s = summary_numbers(kTmp + "/lossy_ecu.json");
    ASSERT_FALSE(kv.empty()) << "no final statistics line";
    EXPECT_GT(s.at("drop"), 60);
    EXPECT_GT(s.at("reorder"), 10);
    EXPECT_GT(s.at("delay"), 5);
    EXPECT_EQ(s.at("restart"), 2);
    EXPECT_EQ(num(kv, "accepted"), static_cast<long>(s.at("processed")));
    EXPECT_EQ(num(kv, "replies"), static_cast<long>(s.at("processed")));
    EXPECT_EQ(num(kv, "restarts"), 3);  // the first start and two restarts
    EXPECT_EQ(num(kv, "dropped"), static_cast<long>(s.at("expected_runtime_drops")));
    EXPECT_EQ(num(kv, "drop_stale"), static_cast<long>(s.at("expected_stale")));
    EXPECT_EQ(num(kv, "drop_session"), static_cast<long>(s.at("expected_session")));
    EXPECT_EQ(s.at("replies") + s.at("missing_replies"), s.at("processed"));
    EXPECT_GE(s.at("late_replies"), s.at("delay") - 1);
    EXPECT_GT(num(kv, "seq_gaps"), 0);
    const auto e = compare_with_inprocess("lossy", rtloop::LoopConfig{}, {400, 700});
    EXPECT_EQ(e.mismatches, 0);
}

TEST(Faults, RuntimeBuiltForAnotherNetworkRefusesEverything) {
    Runtime rt("hash", {});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "hash", {"--fast", "--cycles", "40", "--reply-timeout-ms", "20", "--hash",
                                             "0123456789abcdef"}),
                  "hash_ecu"),
              0);
    const auto kv = rt.stop();
    EXPECT_EQ(num(kv, "accepted"), 0);
    EXPECT_EQ(num(kv, "drop_hash"), 40);
    EXPECT_EQ(summary_numbers(kTmp + "/hash_ecu.json").at("replies"), 0);
}

TEST(Faults, DeadlineOverrunSendsTheFlaggedFallback) {
    Runtime rt("deadline", {"--deadline-ms", "0.001"});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "deadline", {"--fast", "--cycles", "100", "--warmup", "10"}), "deadline_ecu"), 0);
    const auto kv = rt.stop();
    const auto s = summary_numbers(kTmp + "/deadline_ecu.json");
    EXPECT_EQ(s.at("replies"), 100);
    EXPECT_EQ(s.at("fallbacks"), 90);
    EXPECT_EQ(s.at("deadline_flags"), 90);
    EXPECT_EQ(num(kv, "deadline_misses"), 90);
    // every control is inside the hardware bounds
    const auto log = rtloop::read_sim_log(kTmp + "/deadline_ecu.csv");
    ecusim::Scenario sc(ecusim::ScenarioConfig{});
    for (size_t k = 0; k < log.rows.size(); ++k)
        for (int j = 0; j < rtloop::NU; ++j) {
            const double u = log.num(k, "u_cmd" + std::to_string(j));
            EXPECT_GE(u, sc.u_lower(j));
            EXPECT_LE(u, sc.u_upper(j));
        }
}

TEST(Runtime, SigintShutsDownCleanlyWithAFinalStatisticsLine) {
    Runtime rt("sigint", {});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "sigint", {"--fast", "--cycles", "30"}), "sigint_ecu"), 0);
    int rc = -1;
    const auto kv = rt.stop(SIGINT, &rc);
    EXPECT_EQ(rc, 0);
    EXPECT_EQ(num(kv, "replies"), 30);
    EXPECT_EQ(kv.count("signal") ? kv.at("signal") : "", "SIGINT");
}

TEST(Runtime, MemoryStaysFlat) {
    Runtime rt("memory", {"--log", kTmp + "/memory_runtime.csv", "--log-max-bytes", "65536"});
    ASSERT_GT(rt.port, 0);
    ASSERT_EQ(run(sim_args(rt, "memory1", {"--fast", "--cycles", "300"}), "memory1_ecu"), 0);
    const long rss1 = rt.rss_kb();
    ASSERT_EQ(run(sim_args(rt, "memory2", {"--fast", "--cycles", "3000", "--bad", "20", "--corrupt", "20"}), "memory2_ecu"), 0);
    const long rss2 = rt.rss_kb();
    const auto kv = rt.stop();
    EXPECT_EQ(num(kv, "replies"), 3300);
    // no allocation per cycle: 3000 cycles with a leak of even 32 bytes each would add 96 kB
    // (sanitizer builds: ASan's allocator and shadow memory move RSS a little on their own)
    const long allowed_kb = RT_SANITIZED ? 1024 : 64;
    EXPECT_LE(rss2 - rss1, allowed_kb) << "RSS grew from " << rss1 << " kB to " << rss2 << " kB";
    struct stat st;
    ASSERT_EQ(stat((kTmp + "/memory_runtime.csv").c_str(), &st), 0);
    EXPECT_LE(st.st_size, 65536);
    ASSERT_EQ(stat((kTmp + "/memory_runtime.csv.1").c_str(), &st), 0);
    EXPECT_LE(st.st_size, 65536);
}

TEST(Runtime, BadCommandLineAndConfigExitNonzeroNamingTheFlag) {
    EXPECT_EQ(run({RT_RUNTIME_BIN, "--ecu", "any", "--port", "abc"}, "cli1"), 2);
    EXPECT_NE(slurp(kTmp + "/cli1.err").find("--port: expected an integer"), std::string::npos);
    const std::string conf = kTmp + "/bad.conf";
    std::ofstream(conf) << "ecu = any\ndeadline-ms = soon\n";
    EXPECT_EQ(run({RT_RUNTIME_BIN, "--config", conf}, "cli2"), 2);
    EXPECT_NE(slurp(kTmp + "/cli2.err").find("line 2: key deadline-ms"), std::string::npos) << slurp(kTmp + "/cli2.err");
    EXPECT_EQ(run({RT_ECU_SIM_BIN, "--drop", "200"}, "cli3"), 2);
    EXPECT_NE(slurp(kTmp + "/cli3.err").find("--drop: expected a number"), std::string::npos);
    EXPECT_EQ(run({RT_ECU_SIM_BIN, "--mismatch", "nonsense"}, "cli4"), 2);
    EXPECT_NE(slurp(kTmp + "/cli4.err").find("--mismatch: unknown mismatch case"), std::string::npos);
}

TEST(Runtime, RealTimeOptionsFailGracefully) {
    Runtime rt("rtopts", {"--cpu", "4000", "--rt-priority", "10", "--mlockall"});
    ASSERT_GT(rt.port, 0) << slurp(rt.p.err);
    ASSERT_EQ(run(sim_args(rt, "rtopts", {"--fast", "--cycles", "20"}), "rtopts_ecu"), 0);
    const auto kv = rt.stop();
    EXPECT_EQ(num(kv, "replies"), 20);
    const std::string err = slurp(rt.p.err);
    EXPECT_NE(err.find("warning: cpu 4000:"), std::string::npos) << err;
    EXPECT_TRUE(err.find("SCHED_FIFO priority 10") != std::string::npos ||
                err.find("warning: rt-priority 10:") != std::string::npos) << err;
    EXPECT_TRUE(err.find("memory locked") != std::string::npos || err.find("warning: mlockall") != std::string::npos)
        << err;
}

// ---- issue 23: flood, stall, takeover ----

namespace {

// Sends valid requests with RESTART of a given session and seq (plausible HCCI values) from 127.0.0.1, an
// ephemeral port, to the runtime's port.
struct ForgedSender {
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    nmpc_layout L{};
    std::vector<double> y, u, r;
    explicit ForgedSender(int port) {
        a.sin_family = AF_INET;
        a.sin_port = htons(static_cast<uint16_t>(port));
        inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
        L.ny = rtloop::NY;
        L.nu = rtloop::NU;
        L.n_ref = rtloop::NREF;
        nmpc_parse_hash(rt_server_spec_hash(), &L.spec_hash);
        y.assign(L.ny, 3.0);
        u.assign(L.nu, 0.5);
        r.assign(static_cast<size_t>(L.n_ref) * L.ny, 3.0);
        y[1] = r[1] = 6.0;
        u[2] = 200.0;
    }
    void send(uint32_t session, uint32_t seq) {
        nmpc_header h{};
        h.session = session;
        h.seq = seq;
        h.flags = NMPC_REQ_ENABLE | NMPC_REQ_RESTART;
        uint8_t b[NMPC_PROTO_MAX_DATAGRAM];
        const size_t len = nmpc_pack_request(&L, &h, y.data(), u.data(), r.data(), b, sizeof b);
        sendto(fd, b, len, 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
    }
    ~ForgedSender() { close(fd); }
};

// Sends valid-looking requests (a random new session with RESTART, the runtime's layout) from 127.0.0.1,
// another port than the ECU's, as fast as one socket can, until stop is set or max_packets are sent.
struct Flooder {
    std::atomic<bool> stop{false};
    std::atomic<long> sent{0};
    double seconds = 0;
    std::thread t;
    Flooder(int port, long max_packets) {
        t = std::thread([this, port, max_packets] {
            ForgedSender fs(port);
            const auto t0 = std::chrono::steady_clock::now();
            long n = 0;
            for (; n < max_packets && !stop.load(std::memory_order_relaxed); ++n)
                fs.send(static_cast<uint32_t>(0x5EED0000u + (n >> 6)), static_cast<uint32_t>(n));
            seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            sent = n;
        });
    }
    void finish() {
        stop = true;
        if (t.joinable()) t.join();
    }
    ~Flooder() { finish(); }
};


struct FloodResult {
    long sent = 0, replies = 0, cycles = 0;
    double seconds = 0, on_time = 0;
    std::map<std::string, std::string> kv;
};

// The ECU at its cycle period (10 ms, real time, the ECU's 22 ms reply timeout) beside a local flooder
// sending as fast as it can from 127.0.0.1, another port. Bounded: 300 cycles (3 s); the flooder starts
// 200 ms before the ECU and stops when the ECU is done, after at most 30 M datagrams.
FloodResult flood_run(const std::string& tag, const std::vector<std::string>& rt_extra, bool pin,
                      const std::vector<std::string>& sim_extra) {
    FloodResult f;
    std::remove((kTmp + "/" + tag + "_runtime.csv").c_str());
    std::vector<std::string> extra = rt_extra;
    extra.insert(extra.end(), {"--log", kTmp + "/" + tag + "_runtime.csv"});
    Runtime rt(tag, extra, pin);
    if (rt.port <= 0) {
        ADD_FAILURE() << slurp(rt.p.err);
        return f;
    }
    Flooder fl(rt.port, 30000000L);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    f.cycles = 300;
    std::vector<std::string> sx = {"--cycles", std::to_string(f.cycles), "--period-ms", "10"};
    sx.insert(sx.end(), sim_extra.begin(), sim_extra.end());
    const int rc = run(sim_args(rt, tag, sx), tag + "_ecu");
    fl.finish();
    f.kv = rt.stop();
    EXPECT_EQ(rc, 0);
    const auto s = summary_numbers(kTmp + "/" + tag + "_ecu.json");
    f.sent = fl.sent.load();
    f.seconds = fl.seconds;
    f.replies = static_cast<long>(s.at("replies"));
    f.on_time = f.replies / static_cast<double>(f.cycles);
    std::printf("[ flood    ] %s: %ld flood datagrams in %.2f s (%.0f per s) from 127.0.0.1; ECU cycles answered on "
                "time: %ld of %ld (%.2f %%); runtime rx %ld, accepted %ld, kernel_drops %ld, drop_auth %ld\n",
                tag.c_str(), f.sent, f.seconds, f.sent / std::max(f.seconds, 1e-9), f.replies, f.cycles,
                100.0 * f.on_time, num(f.kv, "rx"), num(f.kv, "accepted"), num(f.kv, "kernel_drops"),
                num(f.kv, "drop_auth"));
    // the per-cycle log: the header, the ECU's cycles, and at most 20 lines of dropped datagrams per second
    // (the run lasts about 3.5 s: 4 one-second windows at most)
    const std::string csv = slurp(kTmp + "/" + tag + "_runtime.csv");
    const long lines = static_cast<long>(std::count(csv.begin(), csv.end(), '\n'));
    EXPECT_GE(lines, num(f.kv, "accepted") + 1) << tag;
    EXPECT_LE(lines, num(f.kv, "accepted") + 1 + 4 * 20) << tag;
    return f;
}

std::string flood_key() {
    const std::string path = kTmp + "/flood.key";
    std::remove(path.c_str());
    std::ofstream(path) << "8d3f0c2a9b7e41d6a5c8e2f01b3d4c6e7f8091a2b3c4d5e6f708192a3b4c5d6e\n";
    chmod(path.c_str(), 0600);
    return path;
}

}  // namespace

// The ECU pinned by address and port: the socket filter drops the flood before it takes queue space;
// >= 99 % of the ECU's cycles are answered in time at normal priority.
TEST(Flood, PinnedEcuIsAnsweredOnTimeBesideALocalFlooder) {
    const auto f = flood_run("flood_pinned", {}, true, {});
    EXPECT_GE(f.on_time, 0.99);
    EXPECT_GT(f.sent, 100000L);                       // it was a flood
    EXPECT_EQ(num(f.kv, "rx"), num(f.kv, "accepted"));  // none of it reached user space
    EXPECT_GT(num(f.kv, "kernel_drops"), 0);
}

// --ecu 127.0.0.1 without a port, with the shared key: the flood from the ECU's own address passes the
// filter and is dropped in user space (no MAC), counted without a log line per datagram; none of it is
// accepted and the ECU's session is never replaced. The on-time figure is printed, not asserted: here the
// runtime's user-space capacity bounds it (docs/runtime.md; pin the port for the >= 99 % guarantee).
TEST(Flood, KeyedEcuWithoutPortBesideALocalFlooder) {
    if (!rt_key_supported()) GTEST_SKIP() << "built without Nettle";
    const std::string key = flood_key();
    const auto f = flood_run("flood_keyed", {"--key", key}, false, {"--key", key});
    EXPECT_GT(num(f.kv, "drop_auth"), 10000L);
    EXPECT_EQ(num(f.kv, "drop_session"), 0);
    EXPECT_EQ(num(f.kv, "restarts"), 1);
    EXPECT_LE(num(f.kv, "accepted"), f.cycles);  // only the ECU's requests
    EXPECT_GT(f.replies, 0);
}

// A 200 ms stall of the runtime (SIGSTOP) while the ECU sends every 10 ms (its reply timeout 5 ms, so that it
// goes on sending at its period while no replies come): the requests that waited past
// the 22 ms deadline in the socket's queue are answered with STALE|DEADLINE|FALLBACK and counted, their
// age (from the kernel's time stamp) in queue_us.
TEST(Faults, StalledRuntimeFlagsStaleRequests) {
    std::remove((kTmp + "/stall_runtime.csv").c_str());
    Runtime rt("stall", {"--log", kTmp + "/stall_runtime.csv"});
    ASSERT_GT(rt.port, 0);
    const Proc ecu = spawn(sim_args(rt, "stall", {"--cycles", "100", "--period-ms", "10", "--reply-timeout-ms", "5"}),
                           "stall_ecu");
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
    kill(rt.p.pid, SIGSTOP);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    kill(rt.p.pid, SIGCONT);
    ASSERT_EQ(wait_exit(ecu), 0);
    const auto kv = rt.stop();
    // 200 ms / 10 ms = 20 requests queued, of which those older than 22 ms when read (about 18) are stale;
    // at least 10 leaves room for the scheduling of a shared machine
    EXPECT_GE(num(kv, "stale_requests"), 10);
    EXPECT_GE(num(kv, "deadline_misses"), num(kv, "stale_requests"));
    EXPECT_EQ(num(kv, "accepted"), 100);
    const auto log = rtloop::read_sim_log(kTmp + "/stall_runtime.csv");
    long flagged = 0;
    for (size_t k = 0; k < log.rows.size(); ++k)
        if (static_cast<long>(log.num(k, "rep_flags")) & NMPC_REP_STALE) {
            ++flagged;
            EXPECT_GE(log.num(k, "queue_us"), 22000.0) << "row " << k;
            EXPECT_GE(log.num(k, "turnaround_us"), log.num(k, "queue_us")) << "row " << k;
        }
    EXPECT_EQ(flagged, num(kv, "stale_requests"));
    std::printf("[ stall    ] 200 ms stall: %ld stale requests flagged, queue_us_max %s\n", flagged,
                kv.at("queue_us_max").c_str());
}

// --ecu 127.0.0.1 (no port, no key): while the ECU pauses longer than --session-timeout-ms, a forged
// RESTART from another port takes the idle session; the ECU's requests are then refused, it declares the
// session dead after --dead-after 5 misses and starts a new one, which the runtime accepts once the forged
// session is idle for the timeout. The last 50 cycles are all answered.
TEST(Faults, EcuRecoversASessionTakenWhileIdle) {
    Runtime rt("takeover", {"--session-timeout-ms", "300"}, false);
    ASSERT_GT(rt.port, 0);
    const Proc ecu = spawn(sim_args(rt, "takeover", {"--cycles", "150", "--period-ms", "20", "--dead-after", "5"}),
                           "takeover_ecu");
    std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    kill(ecu.pid, SIGSTOP);
    std::this_thread::sleep_for(std::chrono::milliseconds(350));
    ForgedSender(rt.port).send(0xBADu, 0);  // one forged RESTART
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    kill(ecu.pid, SIGCONT);
    ASSERT_EQ(wait_exit(ecu), 0);
    const auto kv = rt.stop();
    const auto s = summary_numbers(kTmp + "/takeover_ecu.json");
    EXPECT_GE(s.at("recoveries"), 1);
    EXPECT_GE(num(kv, "restarts"), 3);  // start, forged, recovery
    EXPECT_GT(num(kv, "drop_session"), 0);
    const auto log = rtloop::read_sim_log(kTmp + "/takeover_ecu.csv");
    ASSERT_EQ(log.rows.size(), 150u);
    // the session is back well before cycle 100; a loaded 2-core machine may still miss the odd reply
    int replied = 0;
    for (size_t k = 100; k < 150; ++k) replied += log.num(k, "reply") == 1;
    EXPECT_GE(replied, 45) << "of the last 50 cycles";
}
