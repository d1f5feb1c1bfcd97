// Closed-loop simulation of the generated HCCI NMPC on the plant simulator (examples/hcci/plant): the
// experiment of Gordon et al. (650 cycles, IMEP steps, CA50 reference 6 CAD aTDC), run in software.
//
// This library holds everything except the command line, so that the tests drive exactly the loop the
// executable runs. docs_closed_loop.md describes the loop, the reference profile, the observer, the
// warm-up and the output files.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hcci_plant.hpp"
#include "hcci_solver.h"

namespace hcci_cl {

// ---- the experiment ----

// IMEP reference: a step profile, one level per segment of kSegmentCycles cycles, the levels in the
// order of imep_levels(), repeated when a run is longer than all segments. 13 segments x 50 cycles =
// the paper's 650 cycles.
constexpr int kSegmentCycles = 50;
const std::vector<double>& imep_levels();
double imep_reference(int cycle);
// CA50 reference of the paper: an efficient phasing point, constant.
constexpr double kCa50ReferenceCad = 6.0;

// The inputs held during the warm-up (before the controller starts): a fixed low-load operating point,
// DOI_fuel 0.6 ms, DOI_water 0.5 ms and the NVO of the design note's feed-forward table for CA50 ~ 6 at
// these injections (226 CAD). IMEP there is ~2.1 bar, close to the first reference level (2.0 bar).
constexpr std::array<double, HCCI_NU> kWarmupInputs = {0.6, 0.5, 226.0};
constexpr int kDefaultWarmupCycles = 100;

// Output constraint table checked on the measured outputs (the paper's Table 2 with the experiment's
// 300 ppm NOx limit). A missing side is +-infinity.
struct OutputConstraint {
    const char* name;  // as in the spec
    const char* unit;
    int index;         // HCCI_Y_*
    double lower, upper;
};
const std::array<OutputConstraint, HCCI_NY>& output_constraints();

// The paper's figures, for the comparison table and the "met goal" column.
struct PaperFigures {
    static constexpr double imep_rmse_bar = 0.133;
    static constexpr double ca50_rmse_cad = 1.83;
    static constexpr double nox_worst_ppm = 305.0;  // the one violation (cycle 552)
    static constexpr int nox_violations = 1;
    static constexpr double solve_mean_us = 1180.0;  // Cortex-A72 at 2.2 GHz
    static constexpr double solve_max_us = 1400.0;   // "below 1.4 ms"
    static constexpr double model_imep_rmse_bar = 0.09;  // closed-loop one-step prediction
    static constexpr double model_ca50_rmse_cad = 1.27;
    static constexpr int sqp_iterations = 3;
    static constexpr int cycles = 650;
};

// ---- the spec ----

// What the driver needs from the spec file, read at run time. load_spec_info() throws
// std::runtime_error (message naming the file) when the file is unreadable, is not a spec, or is not the
// spec the linked solver was generated from (its canonical-JSON hash differs from HCCI_SPEC_HASH).
struct SpecInfo {
    std::string path;
    std::string hash;         // FNV-1a 64 of the canonical JSON, as nmpcgen computes it
    std::string network_hash; // network_hash() of the spec: its signals, network and test vectors
    std::string description;
    bool trained = false;     // false when the description contains "UNTRAINED"
    std::array<double, HCCI_NU> u_lower{}, u_upper{};  // hardware bounds (the spec's mpc.inputs)
    std::array<std::string, HCCI_NU> input_names;
    std::array<std::string, HCCI_NY> output_names;
    std::vector<std::string> state_names;  // HCCI_NX names: c0.., h0.. per LSTM layer (c before h)
};
std::string spec_hash_of_text(const std::string& json_text);
// Hash of the spec's network part (inputs, outputs, network, test_vectors), independent of number
// formatting; examples/hcci/training/network_hash.py computes the same for the training report.
std::string network_hash(const nlohmann::json& spec);
SpecInfo load_spec_info(const std::string& path);

// ---- one run ----

enum class Mode { sqp, rti };

struct Config {
    int cycles = PaperFigures::cycles;
    int warmup_cycles = kDefaultWarmupCycles;
    std::uint64_t seed = 1;  // data generation used seed 0; a nominal test uses a new seed
    bool noise = true;
    std::string mismatch = "nominal";
    Mode mode = Mode::sqp;
    bool preview = false;  // false: every stage gets this cycle's reference (the experiment)
    // Offset-free tracking: the generated controller's output-disturbance estimate (the spec's
    // mpc.disturbance gains, docs/formulation.md "Offset-free tracking"). false sets the gains to 0,
    // which is the paper's controller (no integral action).
    bool disturbance = true;
    // RTI's input step limit (opt.rti_input_step_limit, a fraction of each input's range); < 0: the spec's
    double rti_input_step_limit = -1;
    // RTI's advanced-step iterations in prepare() (opt.rti_preparation_iterations); < 0: the spec's
    int rti_preparation_iterations = -1;
};

// One controlled cycle k. The solve at k starts from z0 = (x0, y_prev, u_prev): the observer's LSTM
// state after cycle k-1, the outputs measured in cycle k-1 and the inputs applied in cycle k-1.
struct CycleRecord {
    int cycle = 0;
    double imep_ref = 0, ca50_ref = 0;
    std::array<double, HCCI_NY> y_meas{};   // measured outputs of cycle k (noise included)
    std::array<double, HCCI_NY> y_true{};   // the same without measurement noise
    std::array<double, HCCI_NY> y_pred{};   // the solver's plan: stage-0 prediction of cycle k (y_dist included)
    std::array<double, HCCI_NY> y_dist{};   // the solver's output-disturbance estimate used in that solve
    // The model's one-step prediction of cycle k from the measured state (the observer's, made with
    // x(k), y(k-1) and the applied u(k)): what cycles.csv, the figures and the one-step RMSE use. It
    // equals y_pred when the plan is consistent; keeping it separate keeps those figures independent of
    // the solver's bookkeeping.
    std::array<double, HCCI_NY> y_obs_pred{};
    std::array<double, HCCI_NU> u{};        // inputs applied in cycle k
    bool misfire = false;                   // plant flag: misfire or partial burn
    std::array<double, HCCI_NX> x0{};
    std::array<double, HCCI_NY> y_prev{};
    std::array<double, HCCI_NU> u_prev{};
    std::array<std::array<double, HCCI_NU>, HCCI_N> plan_u{};
    std::array<std::array<double, HCCI_NY>, HCCI_N> plan_y{};
    std::array<std::array<double, HCCI_NX>, HCCI_N + 1> plan_x{};
    int status = 0, sqp_iterations = 0, qp_iterations = 0, qp_iterations_max = 0;
    double solve_us = 0;     // wall time of the solve (SQP: solve(); RTI: prepare + feedback)
    double feedback_us = 0;  // RTI: feedback() alone (the latency after the measurement); SQP: = solve_us
};

struct Result {
    Config config;
    SpecInfo spec;
    std::vector<CycleRecord> cycles;
    int warmup_misfires = 0;
};

// Thrown when a control leaves the spec's hardware bounds or is not finite: the generated solver
// guarantees it never happens, so the run stops.
struct HardBoundViolation : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// Runs warm-up and cycles. Throws std::invalid_argument for a bad config (unknown mismatch case,
// cycles < 1, warm-up < 1), HardBoundViolation as above.
Result run_closed_loop(const Config& config, const SpecInfo& spec);

// Forward simulation of the network from z0 with the plan's inputs (docs/formulation.md, augmented
// model), independent of the solver, plus the disturbance estimate y_dist on the outputs: the plan's
// predicted outputs must equal it.
void simulate_plan(const CycleRecord& r, std::array<std::array<double, HCCI_NY>, HCCI_N>& y,
                   std::array<std::array<double, HCCI_NX>, HCCI_N + 1>& x);
// Largest |a - b| / max(1, |b|) between the plan's outputs and states and simulate_plan() over a run.
double plan_consistency_max_rel(const Result& r);

const char* status_name(int status);
bool status_is_valid(int status);  // one of the documented codes returned by solve/feedback

// ---- results ----

// summary.json content (docs_closed_loop.md lists the keys). training_report may be null.
nlohmann::json summarize(const Result& r, const nlohmann::json& training_report);
// Compact table of this run beside the paper's figures.
std::string paper_table(const nlohmann::json& summary);
// One row per cycle; header documented in docs_closed_loop.md.
std::string cycles_csv(const Result& r);
// Writes DIR/summary.json, DIR/cycles.csv and DIR/summary_table.txt (creating DIR). Throws
// std::runtime_error when a file cannot be written.
void write_outputs(const std::string& dir, const Result& r, const nlohmann::json& summary);

// The training report's Table 1 (examples/hcci/training/train.py --report), or null if `path` is empty
// or does not exist. Throws std::runtime_error for a file that exists but is not valid JSON.
nlohmann::json load_training_report(const std::string& path);

}  // namespace hcci_cl
