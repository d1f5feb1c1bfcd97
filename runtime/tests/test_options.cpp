// Command-line flags and config file: values, precedence, and messages that name the flag or key.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "rt_options.h"

namespace {

struct Parsed {
    int rc;
    rt_options o;
    std::string err;
};

Parsed parse(std::vector<std::string> args) {
    args.insert(args.begin(), "nmpc_runtime");
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    Parsed p;
    rt_options_defaults(&p.o);
    char err[2048] = "";
    p.rc = rt_options_parse(static_cast<int>(argv.size()), argv.data(), &p.o, err, sizeof err);
    p.err = err;
    return p;
}

std::string write_file(const std::string& name, const std::string& text) {
    const std::string path = std::string(RT_TEST_TMP) + "/" + name;
    std::ofstream(path) << text;
    return path;
}

}  // namespace

TEST(Options, Defaults) {
    const auto p = parse({"--ecu", "10.0.0.2"});
    ASSERT_EQ(p.rc, 0) << p.err;
    EXPECT_EQ(p.o.port, 5005);
    EXPECT_STREQ(p.o.bind_addr, "0.0.0.0");
    EXPECT_STREQ(p.o.ecu_addr, "10.0.0.2");
    EXPECT_EQ(p.o.ecu_port, -1);
    EXPECT_DOUBLE_EQ(p.o.deadline_ms, 22.0);
    EXPECT_EQ(p.o.mode, RT_MODE_SPEC);
    EXPECT_EQ(p.o.payload, RT_PAYLOAD_AUTO);
    EXPECT_EQ(p.o.rt_priority, 0);
    EXPECT_EQ(p.o.mlockall, 0);
    EXPECT_EQ(p.o.cpu, -1);
}

TEST(Options, AllFlags) {
    const auto p = parse({"--bind", "127.0.0.1", "--port=6000", "--ecu", "192.168.1.10:4000", "--deadline-ms", "15.5",
                          "--mode", "rti", "--max-iterations", "5", "--qp-max-iterations", "12", "--payload", "f32",
                          "--max-abs", "1e4", "--rt-priority", "80", "--mlockall", "--cpu", "3", "--log", "/tmp/x.csv",
                          "--log-max-bytes", "100000", "--stats-interval", "10", "--quiet"});
    ASSERT_EQ(p.rc, 0) << p.err;
    EXPECT_EQ(p.o.port, 6000);
    EXPECT_STREQ(p.o.ecu_addr, "192.168.1.10");
    EXPECT_EQ(p.o.ecu_port, 4000);
    EXPECT_DOUBLE_EQ(p.o.deadline_ms, 15.5);
    EXPECT_EQ(p.o.mode, RT_MODE_RTI);
    EXPECT_EQ(p.o.max_iterations, 5);
    EXPECT_EQ(p.o.qp_max_iterations, 12);
    EXPECT_EQ(p.o.payload, RT_PAYLOAD_F32);
    EXPECT_DOUBLE_EQ(p.o.max_abs, 1e4);
    EXPECT_EQ(p.o.rt_priority, 80);
    EXPECT_EQ(p.o.mlockall, 1);
    EXPECT_EQ(p.o.cpu, 3);
    EXPECT_STREQ(p.o.log_path, "/tmp/x.csv");
    EXPECT_EQ(p.o.log_max_bytes, 100000);
    EXPECT_EQ(p.o.quiet, 1);
}

TEST(Options, BadValuesNameTheFlag) {
    struct Case {
        std::vector<std::string> args;
        std::string expect;
    } cases[] = {
        {{"--ecu", "any", "--port", "abc"}, "--port: expected an integer 0..65535, got 'abc'"},
        {{"--ecu", "any", "--port", "70000"}, "--port:"},
        {{"--ecu", "300.1.1.1"}, "--ecu: expected ADDR[:PORT]"},
        {{"--ecu", "1.2.3.4:0"}, "--ecu: expected ADDR[:PORT] with a port"},
        {{"--ecu", "any", "--bind", "localhost"}, "--bind: expected an IPv4 address"},
        {{"--ecu", "any", "--deadline-ms", "-1"}, "--deadline-ms:"},
        {{"--ecu", "any", "--deadline-ms", "nan"}, "--deadline-ms:"},
        {{"--ecu", "any", "--mode", "fast"}, "--mode: expected sqp, rti or spec, got 'fast'"},
        {{"--ecu", "any", "--payload", "f16"}, "--payload:"},
        {{"--ecu", "any", "--rt-priority", "100"}, "--rt-priority: expected an integer 0..99"},
        {{"--ecu", "any", "--cpu", "x"}, "--cpu:"},
        {{"--ecu", "any", "--log-max-bytes", "10"}, "--log-max-bytes:"},
        {{"--ecu", "any", "--frobnicate", "1"}, "--frobnicate: unknown option"},
        {{"--ecu", "any", "--port"}, "--port: missing value"},
        {{"--ecu", "any", "stray"}, "unexpected argument 'stray'"},
        {{"--port", "5000"}, "--ecu: required"},
    };
    for (const auto& c : cases) {
        const auto p = parse(c.args);
        EXPECT_EQ(p.rc, -1) << c.expect;
        EXPECT_NE(p.err.find(c.expect), std::string::npos) << "got: " << p.err << "\nexpected: " << c.expect;
    }
}

TEST(Options, HelpReturnsUsage) {
    const auto p = parse({"--help"});
    EXPECT_EQ(p.rc, 1);
    EXPECT_NE(p.err.find("--deadline-ms"), std::string::npos);
}

TEST(Options, ConfigFileAndPrecedence) {
    const std::string path = write_file("good.conf",
                                        "# runtime on the Pi\n"
                                        "bind = 192.168.10.2\n"
                                        "port = 5010   # trailing comment\n"
                                        "ecu = 192.168.10.1\n"
                                        "\n"
                                        "deadline-ms = 20\n"
                                        "mode = sqp\n"
                                        "rt-priority = 80\n"
                                        "mlockall = true\n"
                                        "cpu = 3\n");
    auto p = parse({"--config", path});
    ASSERT_EQ(p.rc, 0) << p.err;
    EXPECT_STREQ(p.o.bind_addr, "192.168.10.2");
    EXPECT_EQ(p.o.port, 5010);
    EXPECT_EQ(p.o.rt_priority, 80);
    EXPECT_EQ(p.o.mlockall, 1);
    EXPECT_EQ(p.o.cpu, 3);
    // the command line wins, wherever --config stands
    p = parse({"--port", "6000", "--config", path, "--mode", "rti"});
    ASSERT_EQ(p.rc, 0) << p.err;
    EXPECT_EQ(p.o.port, 6000);
    EXPECT_EQ(p.o.mode, RT_MODE_RTI);
    EXPECT_DOUBLE_EQ(p.o.deadline_ms, 20.0);
}

TEST(Options, BadConfigNamesFileLineAndKey) {
    auto p = parse({"--config", write_file("bad1.conf", "ecu = any\nport = 12x\n")});
    EXPECT_EQ(p.rc, -1);
    EXPECT_NE(p.err.find("line 2: key port: expected an integer"), std::string::npos) << p.err;
    p = parse({"--config", write_file("bad2.conf", "ecu = any\nspeed = 3\n")});
    EXPECT_NE(p.err.find("line 2: key speed: unknown option"), std::string::npos) << p.err;
    p = parse({"--config", write_file("bad3.conf", "ecu any\n")});
    EXPECT_NE(p.err.find("line 1: expected 'key = value'"), std::string::npos) << p.err;
    p = parse({"--config", write_file("bad4.conf", "config = other.conf\n")});
    EXPECT_NE(p.err.find("key config: not allowed"), std::string::npos) << p.err;
    p = parse({"--config", "/nonexistent/x.conf"});
    EXPECT_NE(p.err.find("config: cannot open '/nonexistent/x.conf'"), std::string::npos) << p.err;
}

TEST(Options, HardeningFlags) {
    const auto p = parse({"--ecu", "10.0.0.2:4000", "--key", "/etc/nmpc/k", "--session-timeout-ms", "250",
                          "--plausibility-margin", "0.25", "--max-step", "0"});
    ASSERT_EQ(p.rc, 0) << p.err;
    EXPECT_STREQ(p.o.key_path, "/etc/nmpc/k");
    EXPECT_DOUBLE_EQ(p.o.session_timeout_ms, 250.0);
    EXPECT_DOUBLE_EQ(p.o.plausibility_margin, 0.25);
    EXPECT_DOUBLE_EQ(p.o.max_step, 0.0);
    const auto d = parse({"--ecu", "10.0.0.2"});
    EXPECT_DOUBLE_EQ(d.o.session_timeout_ms, 500.0);
    EXPECT_DOUBLE_EQ(d.o.plausibility_margin, 0.5);
    EXPECT_DOUBLE_EQ(d.o.max_step, 1.0);
    EXPECT_STREQ(d.o.key_path, "");
    auto bad = parse({"--ecu", "10.0.0.2", "--session-timeout-ms", "0"});
    EXPECT_EQ(bad.rc, -1);
    EXPECT_EQ(bad.err, "--session-timeout-ms: expected milliseconds in 1..600000, got '0'");
    bad = parse({"--ecu", "10.0.0.2", "--max-step", "-1"});
    EXPECT_EQ(bad.err, "--max-step: expected a number in 0..1000 (0 = off), got '-1'");
    bad = parse({"--ecu", "10.0.0.2", "--key", ""});
    EXPECT_EQ(bad.err, "--key: expected a file name (at most 511 bytes), got ''");
}
