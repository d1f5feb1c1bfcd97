// hcci_scenario.hpp - the HCCI test bench as the ECU simulator sees it: plant, warm-up input and the
// reference schedule. Shared by the ECU simulator, the in-process reference loop and the control dump,
// so that all three drive the plant identically. This is the plant adapter of the ECU side; the runtime
// itself (runtime/src) has no model-specific code.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "hcci_plant.hpp"
#include "nmpc_binding.h"

namespace ecusim {

constexpr int NU = NMPC_UP(NU);
constexpr int NY = NMPC_UP(NY);
constexpr int NH = NMPC_UP(N);
constexpr int NREF = NH + 1;  // reference stages per request: 0..N
static_assert(NU == 3 && NY == 4, "the HCCI plant adapter maps 3 inputs and 4 outputs");

struct ScenarioConfig {
    std::uint64_t seed = 1;
    bool noise = true;
    std::string mismatch = "nominal";
    int warmup = 20;  // cycles with ENABLE clear after every ECU (re)start
};

class Scenario {
public:
    explicit Scenario(const ScenarioConfig& c);
    // One engine cycle with the commanded input: measured outputs and the input actually applied.
    void step(const double u_cmd[NU], double y[NY], double u_applied[NU]);
    // Input of the ECU's own open-loop calibration (warm-up, NMPC disabled).
    void open_loop_input(double u[NU]) const;
    // Reference for the outputs of cycle k; the request of cycle k carries stages i = 0..N for cycles k+1+i.
    void reference(long k, double yref[NY]) const;
    void horizon_reference(long k, double yref[NREF * NY]) const;
    // Outputs with a positive weight in the spec (tracked), for the RMSE.
    bool tracked(int o) const { return w_y_[o] > 0; }
    double u_lower(int j) const { return lo_[j]; }
    double u_upper(int j) const { return hi_[j]; }
    const ScenarioConfig& config() const { return cfg_; }

private:
    ScenarioConfig cfg_;
    hcci::Plant plant_;
    double default_ref_[NY];
    double w_y_[NY];
    double lo_[NU], hi_[NU];
    double u_open_[NU];
};

}  // namespace ecusim
