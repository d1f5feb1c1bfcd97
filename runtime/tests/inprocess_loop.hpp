// inprocess_loop.hpp - the closed loop of the loopback tests without UDP: the same plant, references and
// ECU behaviour as nmpc_ecu_sim, and the same observer + solver sequence as nmpc_runtime, called directly
// through the generated API. With the events of a faulty run (what reached the runtime in order, which
// replies the ECU used, where sessions started) it reproduces that run too.
#pragma once

#include <string>
#include <vector>

#include "hcci_scenario.hpp"

namespace rtloop {

using ecusim::NU;
using ecusim::NY;
using ecusim::NREF;

struct Events {                  // one entry per cycle; empty vectors: the fault-free run
    std::vector<char> processed;     // the request reached the runtime in order
    std::vector<char> session_start; // first processed request of an ECU session (runtime resets)
    std::vector<char> reply;         // the ECU used a reply in this cycle
    std::vector<long> restarts;      // cycles at which the ECU restarted
};

struct Cycle {
    bool enabled = false;
    double y[NY], u_applied[NU];
    double u_reply[NU];  // what the runtime would answer (NaN without a solve/echo)
    double u_cmd[NU];    // the ECU's command for the next cycle
};

struct LoopConfig {
    ecusim::ScenarioConfig scenario;
    long cycles = 1000;
    int mode = -1;            // -1 the spec's, 0 SQP, 1 RTI
    int max_iterations = -1;
    bool f32 = false;         // payload rounding of every transferred value
};

std::vector<Cycle> run(const LoopConfig& c, const Events* ev = nullptr);

// Reads the per-cycle CSV of nmpc_ecu_sim (columns by name).
struct SimLog {
    std::vector<std::string> columns;
    std::vector<std::vector<std::string>> rows;
    int col(const std::string& name) const;
    double num(size_t row, const std::string& name) const;
};
SimLog read_sim_log(const std::string& path);

}  // namespace rtloop
