// Tests of the HCCI closed loop (closed_loop_core + hcci_closed_loop + plot_closed_loop.py).
//
// With the committed UNTRAINED spec the tracking figures mean nothing, so these tests check the
// machinery: bounds, statuses, the plan's consistency with the model, the output files, command-line
// errors and the plots. The paper's performance goal is checked only once the spec's description no
// longer says UNTRAINED (ClosedLoopPerformance). No timing is asserted.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "closed_loop_core.hpp"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const char* kSpec = HCCI_CL_DEFAULT_SPEC;

hcci_cl::SpecInfo spec() {
    static const hcci_cl::SpecInfo s = hcci_cl::load_spec_info(kSpec);
    return s;
}

// A fresh folder per test, removed afterwards.
class TempDir {
public:
    TempDir() {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        std::string name = std::string(info->test_suite_name()) + "_" + info->name();
        for (char& c : name)
            if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
        path_ = fs::temp_directory_path() / ("hcci_cl_" + std::to_string(getpid()) + "_" + name);
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~TempDir() { fs::remove_all(path_); }
    fs::path operator/(const std::string& p) const { return path_ / p; }
    const fs::path& path() const { return path_; }

private:
    fs::path path_;
};

// Runs a shell command, returns its exit status; stdout and stderr go to `log`.
int run(const std::string& cmd, const fs::path& log) {
    const int st = std::system((cmd + " > '" + log.string() + "' 2>&1").c_str());
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

std::string slurp(const fs::path& p) {
    std::ifstream f(p);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

std::string binary() { return std::string("'") + HCCI_CL_BINARY + "'"; }

// Every number in a JSON tree is finite (nlohmann writes NaN and inf as null; those show up as nulls
// where a number is expected, checked by the callers).
void expect_all_finite(const json& j, const std::string& where) {
    if (j.is_number()) {
        EXPECT_TRUE(std::isfinite(j.get<double>())) << where;
    } else if (j.is_object()) {
        for (const auto& [k, v] : j.items()) expect_all_finite(v, where + "." + k);
    } else if (j.is_array()) {
        for (size_t i = 0; i < j.size(); ++i) expect_all_finite(j[i], where + "[" + std::to_string(i) + "]");
    }
}

double number_at(const json& s, const std::vector<std::string>& path) {
    const json* p = &s;
    std::string where;
    for (const auto& k : path) {
        where += "." + k;
        if (!p->contains(k)) {
            ADD_FAILURE() << "summary.json lacks " << where;
            return NAN;
        }
        p = &(*p)[k];
    }
    EXPECT_TRUE(p->is_number()) << where << " is not a number: " << p->dump();
    return p->is_number() ? p->get<double>() : NAN;
}

// ---------------------------------------------------------------- the reference profile

TEST(ReferenceProfile, StepsWithinThePapersRange) {
    const auto& levels = hcci_cl::imep_levels();
    ASSERT_EQ(levels.size() * hcci_cl::kSegmentCycles, 650u) << "13 segments of 50 cycles make the paper's 650";
    for (double l : levels) {
        EXPECT_GE(l, 1.0);
        EXPECT_LE(l, 6.0);
    }
    EXPECT_EQ(hcci_cl::imep_reference(0), 2.0);
    EXPECT_EQ(hcci_cl::imep_reference(49), 2.0);
    EXPECT_EQ(hcci_cl::imep_reference(50), 3.5);
    EXPECT_EQ(hcci_cl::imep_reference(650), hcci_cl::imep_reference(0)) << "longer runs repeat the profile";
    for (size_t i = 1; i < levels.size(); ++i) EXPECT_NE(levels[i], levels[i - 1]) << "every segment is a step";
}

TEST(SpecInfo, MatchesTheLinkedSolver) {
    const auto s = spec();
    EXPECT_EQ(s.hash, HCCI_SPEC_HASH);
    EXPECT_EQ(s.state_names.size(), static_cast<size_t>(HCCI_NX));
    for (int j = 0; j < HCCI_NU; ++j) EXPECT_LT(s.u_lower[j], s.u_upper[j]);
    EXPECT_EQ(s.input_names[HCCI_U_NVO], "nvo");
}

// The training report's network is recognised by the hash of the spec's network part: an mpc change
// keeps it, a changed weight does not. "08ee97ae9df07093" is network_hash.py's value for specs/hcci.json
// (the same walk in Python), recorded in examples/hcci/training/training_report.json.
TEST(SpecInfo, NetworkHashIgnoresTheMpcSection) {
    const auto s = spec();
    std::ifstream f(s.path);
    std::stringstream text;
    text << f.rdbuf();
    json j = json::parse(text.str());
    EXPECT_EQ(hcci_cl::network_hash(j), s.network_hash);
    EXPECT_EQ(s.network_hash, "08ee97ae9df07093");
    j["mpc"]["horizon"] = 7;
    EXPECT_EQ(hcci_cl::network_hash(j), s.network_hash);
    j["network"]["layers"][0]["bias"][0] = j["network"]["layers"][0]["bias"][0].get<double>() + 1e-12;
    EXPECT_NE(hcci_cl::network_hash(j), s.network_hash);
}

// ---------------------------------------------------------------- short closed-loop runs

struct RunCase {
    const char* name;
    bool noise;
    hcci_cl::Mode mode;
    const char* mismatch;
};

void PrintTo(const RunCase& c, std::ostream* os) { *os << c.name; }

class ClosedLoopRun : public ::testing::TestWithParam<RunCase> {};

// An own forward simulation of the augmented model (docs/formulation.md), deliberately not
// hcci_cl::simulate_plan: the solver's predicted trajectory must be the model's response to its plan.
void forward(const hcci_cl::CycleRecord& r, double y[HCCI_N][HCCI_NY], double x[HCCI_N + 1][HCCI_NX]) {
    double yprev[HCCI_NY];
    for (int o = 0; o < HCCI_NY; ++o) yprev[o] = r.y_prev[o];
    for (int a = 0; a < HCCI_NX; ++a) x[0][a] = r.x0[a];
    for (int i = 0; i < HCCI_N; ++i) {
        double v[HCCI_NV];
        hcci_model_network_input(r.plan_u[i].data(), yprev, v);
        hcci_model_step(x[i], v, x[i + 1], y[i]);
        for (int o = 0; o < HCCI_NY; ++o) yprev[o] = y[i][o];
        // the output-disturbance estimate shifts the predicted outputs, not the fed-back network inputs
        for (int o = 0; o < HCCI_NY; ++o) y[i][o] += r.y_dist[o];
    }
}

TEST_P(ClosedLoopRun, ControlsInBoundsStatusesValidPlanConsistent) {
    const RunCase& c = GetParam();
    hcci_cl::Config cfg;
    cfg.cycles = 120;
    cfg.noise = c.noise;
    cfg.mode = c.mode;
    cfg.mismatch = c.mismatch;
    const auto s = spec();
    const hcci_cl::Result res = hcci_cl::run_closed_loop(cfg, s);
    ASSERT_EQ(res.cycles.size(), 120u);
    double worst = 0, worst_obs = 0;
    for (const auto& r : res.cycles) {
        for (int j = 0; j < HCCI_NU; ++j) {
            ASSERT_TRUE(std::isfinite(r.u[j])) << "cycle " << r.cycle;
            EXPECT_GE(r.u[j], s.u_lower[j]) << "cycle " << r.cycle << " " << s.input_names[j];
            EXPECT_LE(r.u[j], s.u_upper[j]) << "cycle " << r.cycle << " " << s.input_names[j];
            EXPECT_EQ(r.u[j], r.plan_u[0][j]) << "the applied control is the plan's first input";
        }
        EXPECT_TRUE(hcci_cl::status_is_valid(r.status)) << "cycle " << r.cycle << " status " << r.status;
        if (c.mode == hcci_cl::Mode::rti) {
            EXPECT_EQ(r.sqp_iterations, 1);
        }
        // z0 of cycle k holds the input applied in cycle k-1
        if (r.cycle > 0) {
            EXPECT_EQ(r.u_prev, res.cycles[static_cast<size_t>(r.cycle - 1)].u);
        }
        double y[HCCI_N][HCCI_NY], x[HCCI_N + 1][HCCI_NX];
        forward(r, y, x);
        for (int i = 0; i < HCCI_N; ++i)
            for (int o = 0; o < HCCI_NY; ++o) {
                ASSERT_TRUE(std::isfinite(r.plan_y[i][o]));
                worst = std::max(worst, std::fabs(r.plan_y[i][o] - y[i][o]) / std::max(1.0, std::fabs(y[i][o])));
            }
        for (int i = 0; i <= HCCI_N; ++i)
            for (int a = 0; a < HCCI_NX; ++a)
                worst = std::max(worst, std::fabs(r.plan_x[i][a] - x[i][a]) / std::max(1.0, std::fabs(x[i][a])));
        // the observer's one-step prediction (x(k), y(k-1), u(k)) is the plan's stage 0 evaluated again
        for (int o = 0; o < HCCI_NY; ++o)
            worst_obs = std::max(worst_obs, std::fabs(r.y_obs_pred[o] - (r.y_pred[o] - r.y_dist[o])) /
                                                std::max(1.0, std::fabs(r.y_pred[o] - r.y_dist[o])));
    }
    EXPECT_LE(worst, 1e-9) << "the solver's predicted outputs/states (get_plan) differ from the model's forward "
                              "simulation of its plan from the measured z0 (relative; absolute below 1)";
    EXPECT_LE(worst_obs, 1e-9) << "the plan's stage-0 prediction differs from the observer's one-step prediction";
    EXPECT_LE(hcci_cl::plan_consistency_max_rel(res), 1e-9);
}

TEST_P(ClosedLoopRun, IsDeterministic) {
    const RunCase& c = GetParam();
    hcci_cl::Config cfg;
    cfg.cycles = 40;
    cfg.noise = c.noise;
    cfg.mode = c.mode;
    cfg.mismatch = c.mismatch;
    const auto a = hcci_cl::run_closed_loop(cfg, spec()), b = hcci_cl::run_closed_loop(cfg, spec());
    for (size_t k = 0; k < a.cycles.size(); ++k) {
        EXPECT_EQ(a.cycles[k].u, b.cycles[k].u) << k;
        EXPECT_EQ(a.cycles[k].y_meas, b.cycles[k].y_meas) << k;
    }
}

INSTANTIATE_TEST_SUITE_P(Cases, ClosedLoopRun,
                         ::testing::Values(RunCase{"sqp_noise_off", false, hcci_cl::Mode::sqp, "nominal"},
                                           RunCase{"sqp_noise_on", true, hcci_cl::Mode::sqp, "nominal"},
                                           RunCase{"rti_noise_on", true, hcci_cl::Mode::rti, "nominal"},
                                           RunCase{"sqp_sensor_effects", true, hcci_cl::Mode::sqp, "sensor_effects"}),
                         [](const ::testing::TestParamInfo<RunCase>& i) { return std::string(i.param.name); });

// RTI's feedback with fixed_step returns the control without simulating the plan (it keeps the QP's
// linearised prediction), with merit_backtracking (the spec's) its acceptance test simulates it; either
// way the next prepare() must linearise at the model's exact response to the applied input, the state
// z_1 that a simulation of the plan gives: bit for bit, since it is the same evaluation.
TEST(RtiStep, PreparesAtTheModelsResponseToTheAppliedInput) {
    for (int line_search : {1, 0}) {
        SCOPED_TRACE(line_search ? "merit_backtracking" : "fixed_step");
        auto s = std::make_unique<hcci_solver>();
        hcci_solver_init(s.get());
        ASSERT_EQ(s->opt.line_search, 1) << "specs/hcci.json: merit_backtracking";
        s->opt.rti = 1;
        s->opt.line_search = line_search;
        hcci_model m;
        hcci_model_init(&m);
        hcci_real u[HCCI_NU];
        for (int j = 0; j < HCCI_NU; ++j) u[j] = (s->g_lower[j] + s->g_upper[j]) / 2;
        hcci_real ref[HCCI_NY];
        for (int o = 0; o < HCCI_NY; ++o) ref[o] = s->y_ref[0][o];
        for (int k = 0; k < 12; ++k) {
            hcci_real y_meas[HCCI_NY];
            hcci_model_observe(&m, u, m.y_prev, y_meas);  // the model is the plant: y = its own prediction
            for (int o = 0; o < HCCI_NY; ++o) m.y_prev[o] = y_meas[o];
            hcci_solver_set_initial_state(s.get(), m.x, m.y_prev, u);
            ref[0] = k < 6 ? 2.5 : 4.5;  // a step, so that the plan moves
            hcci_solver_set_reference_all(s.get(), ref);
            hcci_solver_feedback(s.get());
            ASSERT_EQ(s->stats.status, HCCI_SUCCESS) << "cycle " << k;
            EXPECT_EQ(s->work.plan_simulated, line_search) << "fixed_step: feedback left the simulation out";
            hcci_real pu[HCCI_N][HCCI_NU], py[HCCI_N][HCCI_NY], px[HCCI_N + 1][HCCI_NX];
            hcci_solver_get_plan(s.get(), pu, py, px);
            hcci_solver_prepare(s.get());
            for (int a = 0; a < HCCI_NX; ++a) EXPECT_EQ(s->work.z0_lin[a], px[1][a]) << "cycle " << k << " LSTM state " << a;
            for (int j = 0; j < HCCI_NU; ++j) EXPECT_EQ(s->work.z0_lin[HCCI_NX + HCCI_NF + j], pu[0][j]) << "cycle " << k << " input " << j;
            hcci_solver_get_control(s.get(), u);
        }
    }
}

// ---------------------------------------------------------------- offset-free tracking (mpc.disturbance)

// The estimate's update inside set_initial_state: y_dist += gain (y_meas - (y_model + y_dist)), y_model
// the model's prediction of that measurement from the previous z_0 and the applied input, computed here
// with the model alone. The spec gives every HCCI output the gain 0.2.
TEST(Disturbance, UpdateIsTheFilteredPredictionError) {
    auto s = std::make_unique<hcci_solver>();
    hcci_solver_init(s.get());
    for (int o = 0; o < HCCI_NY; ++o) {
        EXPECT_EQ(s->dist_gain[o], 0.2) << "specs/hcci.json: mpc.disturbance gain of output " << o;
        EXPECT_EQ(s->y_dist[o], 0.0);
    }
    hcci_model m;
    hcci_model_init(&m);
    const hcci_real u0[HCCI_NU] = {0.6, 0.5, 226.0}, u1[HCCI_NU] = {0.7, 0.4, 220.0};
    hcci_real y0[HCCI_NY] = {2.0, 6.0, 10.0, 2.0};
    hcci_solver_set_initial_state(s.get(), m.x, y0, u0);
    for (int o = 0; o < HCCI_NY; ++o) EXPECT_EQ(s->y_dist[o], 0.0) << "no previous z_0: no update";
    // the model's prediction of the next cycle from z_0 = (x, y0, u0) with u1 applied
    hcci_real v[HCCI_NV], xn[HCCI_NX], y_model[HCCI_NY];
    hcci_model_network_input(u1, y0, v);
    hcci_model_step(m.x, v, xn, y_model);
    const hcci_real y1[HCCI_NY] = {y_model[0] + 0.5, y_model[1] - 1.0, y_model[2] + 40.0, y_model[3]};
    hcci_solver_set_initial_state(s.get(), xn, y1, u1);
    for (int o = 0; o < HCCI_NY; ++o)
        EXPECT_NEAR(s->y_dist[o], 0.2 * (y1[o] - y_model[o]), 1e-12 * std::max(1.0, std::fabs(y1[o]))) << o;
    // the estimate moves every predicted output of the plan by itself
    hcci_solver_solve(s.get());
    hcci_real pu[HCCI_N][HCCI_NU], py[HCCI_N][HCCI_NY];
    hcci_solver_get_plan(s.get(), pu, py, nullptr);
    hcci_real yp[HCCI_NY], x[HCCI_NX], x_next[HCCI_NX];
    std::copy(xn, xn + HCCI_NX, x);
    std::copy(y1, y1 + HCCI_NY, yp);
    for (int i = 0; i < HCCI_N; ++i) {
        hcci_real y[HCCI_NY];
        hcci_model_network_input(pu[i], yp, v);
        hcci_model_step(x, v, x_next, y);
        for (int o = 0; o < HCCI_NY; ++o) EXPECT_NEAR(py[i][o], y[o] + s->y_dist[o], 1e-9 * std::max(1.0, std::fabs(y[o]))) << i;
        std::copy(y, y + HCCI_NY, yp);
        std::copy(x_next, x_next + HCCI_NX, x);
    }
}

hcci_cl::Result full_run(hcci_cl::Config cfg) { return hcci_cl::run_closed_loop(cfg, spec()); }

// Cycles in which a measured output left its constraint (IMEP 1-6 bar, CA50 0-17 CAD, NOx <= 300 ppm,
// MPRR <= 15 bar/CAD), and misfire or partial-burn cycles.
struct Excursions {
    int outputs = 0, misfires = 0;
};
Excursions excursions(const hcci_cl::Result& r) {
    Excursions e;
    for (const auto& c : r.cycles) {
        bool out = false;
        for (const auto& oc : hcci_cl::output_constraints())
            out |= c.y_meas[oc.index] < oc.lower || c.y_meas[oc.index] > oc.upper;
        e.outputs += out;
        e.misfires += c.misfire;
    }
    return e;
}
double rmse(const hcci_cl::Result& r, int o) {
    double se = 0;
    for (const auto& c : r.cycles) se += std::pow(c.y_meas[o] - (o == HCCI_Y_IMEP ? c.imep_ref : c.ca50_ref), 2);
    return std::sqrt(se / static_cast<double>(r.cycles.size()));
}

// The fuel injector delivering 5 % more than commanded shifts the engine map: without the estimate the
// IMEP RMSE is 0.179 bar (seed 1; the paper's goal is 0.133), with it the loop meets the goals (0.08-0.09
// bar). The bound 0.133 is the goal itself; the margin to both measured values is > 0.04 bar.
TEST(Disturbance, OffsetFreeOnTheFuelInjectorMismatch) {
    hcci_cl::Config cfg;
    cfg.mismatch = "fuel_injector_plus5";
    const hcci_cl::Result with = full_run(cfg);
    cfg.disturbance = false;
    const hcci_cl::Result without = full_run(cfg);
    EXPECT_LE(rmse(with, HCCI_Y_IMEP), hcci_cl::PaperFigures::imep_rmse_bar);
    EXPECT_LE(rmse(with, HCCI_Y_CA50), hcci_cl::PaperFigures::ca50_rmse_cad);
    EXPECT_GT(rmse(without, HCCI_Y_IMEP), hcci_cl::PaperFigures::imep_rmse_bar);
    // The IMEP estimate takes up the map shift: at the last cycle (3 bar, fuel 0.79 ms) the plant's 4.2 bar/ms
    // x 5 % of 0.79 ms = 0.166 bar above what the nominal plant's estimate holds at the same cycle and seed
    // (measured 0.192 against 0.025: 0.167). Tolerance 0.05 bar: the slope is the map's linearisation and
    // each estimate carries its own noise (the nominal one 0.025 bar).
    cfg = hcci_cl::Config{};
    const hcci_cl::Result nominal = full_run(cfg);
    const double fuel_ms = with.cycles.back().u[0];
    EXPECT_NEAR(fuel_ms, 0.79, 0.01);
    EXPECT_NEAR(with.cycles.back().y_dist[HCCI_Y_IMEP] - nominal.cycles.back().y_dist[HCCI_Y_IMEP], 4.2 * 0.05 * fuel_ms, 0.05);
    for (const auto& c : without.cycles)
        for (int o = 0; o < HCCI_NY; ++o) ASSERT_EQ(c.y_dist[o], 0.0) << "gains 0: the estimate stays 0";
}

// ---------------------------------------------------------------- start-up and RTI

// Start-up from hcci_solver_init with a cold observer: one warm-up cycle only (the observer's LSTM state
// has seen one measurement). No misfire and no measured output outside its constraint over the 650
// cycles, seeds 1-3 (measured: worst IMEP 1.11 bar, worst CA50 1.55 CAD in the first cycles).
TEST(StartUp, ColdObserverOneWarmupCycle) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
        hcci_cl::Config cfg;
        cfg.warmup_cycles = 1;
        cfg.seed = seed;
        const Excursions e = excursions(full_run(cfg));
        EXPECT_EQ(e.misfires, 0) << "seed " << seed;
        EXPECT_EQ(e.outputs, 0) << "seed " << seed;
    }
}

// RTI as the spec configures it (2 advanced-step iterations in prepare(), the step limit and the
// acceptance test) on the noise-free nominal plant, with and without the disturbance estimate: no misfire,
// no output outside its constraint, and an IMEP RMSE within 1.5x of the SQP's in the same build (measured
// 0.080 / 0.082 bar against the SQP's 0.082 / 0.084: 0.98x; classic RTI, one QP per cycle: 0.135 / 0.136,
// 1.64x). Both runs are deterministic; 1.5x is the requirement itself, 0.085 bar what k = 2 reaches with a
// margin of 3 % for the compiler's rounding.
TEST(Rti, NoiseFreeNominalWithinOneAndAHalfTimesTheSqp) {
    for (bool dist : {true, false}) {
        hcci_cl::Config cfg;
        cfg.noise = false;
        cfg.disturbance = dist;
        const double sqp = rmse(full_run(cfg), HCCI_Y_IMEP);
        cfg.mode = hcci_cl::Mode::rti;
        const hcci_cl::Result r = full_run(cfg);
        const Excursions e = excursions(r);
        EXPECT_EQ(e.misfires, 0) << "estimate " << dist;
        EXPECT_EQ(e.outputs, 0) << "estimate " << dist;
        EXPECT_LE(rmse(r, HCCI_Y_IMEP), 1.5 * sqp) << "estimate " << dist << ", SQP " << sqp;
        EXPECT_LE(rmse(r, HCCI_Y_IMEP), 0.085) << "estimate " << dist;  // the spec's k = 2 (k = 1: 0.087 / 0.085)
        EXPECT_LE(rmse(r, HCCI_Y_CA50), hcci_cl::PaperFigures::ca50_rmse_cad) << "estimate " << dist;
    }
}

// Classic RTI (opt.rti_preparation_iterations = 0: linearised at the shifted plan, one QP per cycle)
// stays safe on its own through the trust region and the acceptance test: no misfire, no excursion on
// the noise-free nominal plant either way, IMEP RMSE 0.135 / 0.136 bar measured (bound 0.140: the margin
// is for the compiler's rounding).
TEST(Rti, ClassicPreparationNoiseFreeNominal) {
    for (bool dist : {true, false}) {
        hcci_cl::Config cfg;
        cfg.mode = hcci_cl::Mode::rti;
        cfg.rti_preparation_iterations = 0;
        cfg.noise = false;
        cfg.disturbance = dist;
        const hcci_cl::Result r = full_run(cfg);
        const Excursions e = excursions(r);
        EXPECT_EQ(e.misfires, 0) << "estimate " << dist;
        EXPECT_EQ(e.outputs, 0) << "estimate " << dist;
        EXPECT_LE(rmse(r, HCCI_Y_IMEP), 0.140) << "estimate " << dist;
        EXPECT_LE(rmse(r, HCCI_Y_CA50), hcci_cl::PaperFigures::ca50_rmse_cad) << "estimate " << dist;
    }
}

// RTI in every mismatch case, noise-free, with and without the estimate: no misfire and no measured
// output outside its constraint in any of the 32 runs (one advanced-step iteration leaves one cycle of
// IMEP at 0.90 bar in fuel_injector_plus5 with the estimate, at the 5 -> 2 bar step, where the SQP
// has a partial burn at 0.82 bar; the full step of classic RTI within a limit of 0.2 had 3 misfire
// cycles either way).
TEST(Rti, NoiseFreeMismatchCasesWithAndWithoutEstimate) {
    for (const std::string& m : hcci::mismatch_case_names())
        for (bool dist : {true, false}) {
            hcci_cl::Config cfg;
            cfg.mode = hcci_cl::Mode::rti;
            cfg.noise = false;
            cfg.mismatch = m;
            cfg.disturbance = dist;
            const Excursions e = excursions(full_run(cfg));
            EXPECT_EQ(e.misfires, 0) << m << ", estimate " << dist;
            EXPECT_EQ(e.outputs, 0) << m << ", estimate " << dist;
        }
}

// RTI on the noisy nominal plant, seeds 1-5, with and without the estimate: no misfire, no measured
// output outside its constraint (classic RTI's full step within a limit of 0.2 lost the engine with
// the estimate at seeds 1 and 2: 2 and 1 misfire cycles).
TEST(Rti, NoisySeedsWithAndWithoutEstimate) {
    for (std::uint64_t seed = 1; seed <= 5; ++seed)
        for (bool dist : {true, false}) {
            hcci_cl::Config cfg;
            cfg.mode = hcci_cl::Mode::rti;
            cfg.seed = seed;
            cfg.disturbance = dist;
            const Excursions e = excursions(full_run(cfg));
            EXPECT_EQ(e.misfires, 0) << "seed " << seed << ", estimate " << dist;
            EXPECT_EQ(e.outputs, 0) << "seed " << seed << ", estimate " << dist;
        }
}

TEST(ClosedLoopConfig, RejectsBadValues) {
    hcci_cl::Config cfg;
    cfg.cycles = 0;
    EXPECT_THROW(hcci_cl::run_closed_loop(cfg, spec()), std::invalid_argument);
    cfg = hcci_cl::Config{};
    cfg.mismatch = "no_such_case";
    EXPECT_THROW(hcci_cl::run_closed_loop(cfg, spec()), std::invalid_argument);
}

// ---------------------------------------------------------------- the executable

void check_summary(const json& s, int cycles) {
    EXPECT_EQ(s.at("cycles").get<int>(), cycles);
    for (const auto& p : std::vector<std::vector<std::string>>{
             {"imep_rmse_bar"}, {"ca50_rmse_cad"}, {"solve_time_us", "mean"}, {"solve_time_us", "p99"},
             {"solve_time_us", "max"}, {"sqp_iterations", "mean"}, {"sqp_iterations", "max"},
             {"qp_iterations", "mean"}, {"qp_iterations", "max"}, {"fuel_used_ms"}, {"water_used_ms"},
             {"model_one_step_rmse", "imep_bar"}, {"model_one_step_rmse", "ca50_cad"},
             {"plan_consistency_max_rel"}, {"violations_total"}})
        number_at(s, p);
    for (const char* o : {"imep", "ca50", "nox", "mprr"}) {
        number_at(s, {"violations", o, "count"});
        number_at(s, {"violations", o, "worst"});
        number_at(s, {"violations", o, "worst_cycle"});
        number_at(s, {"violations", o, "upper"});
    }
    EXPECT_EQ(s["violations"]["nox"]["upper"].get<double>(), 300.0);
    EXPECT_EQ(s["violations"]["mprr"]["upper"].get<double>(), 15.0);
    ASSERT_TRUE(s.contains("status_counts"));
    int n = 0;
    for (const auto& [name, count] : s["status_counts"].items()) {
        EXPECT_TRUE(name == "SUCCESS" || name == "NAN_DETECTED" || name == "MAXITER" || name == "MINSTEP" ||
                    name == "QP_FAILURE" || name == "INFEASIBLE")
            << name;
        n += count.get<int>();
    }
    EXPECT_EQ(n, cycles);
    for (const auto& [name, h] : s["hard_bound_violations"].items()) EXPECT_EQ(h["count"].get<int>(), 0) << name;
    EXPECT_LE(s["plan_consistency_max_rel"].get<double>(), 1e-9);
    EXPECT_TRUE(s.contains("goal") && s["goal"].contains("met"));
    expect_all_finite(s, "summary");
}

TEST(ClosedLoopBinary, WritesSummaryCsvAndTable) {
    TempDir t;
    const fs::path out = t / "out";
    ASSERT_EQ(run(binary() + " --cycles 120 --seed 3 --out '" + out.string() + "'", t / "log"), 0) << slurp(t / "log");
    const std::string log = slurp(t / "log");
    EXPECT_NE(log.find("IMEP RMSE"), std::string::npos) << log;
    EXPECT_NE(log.find("paper"), std::string::npos) << log;
    const json s = json::parse(slurp(out / "summary.json"));
    check_summary(s, 120);
    EXPECT_EQ(s["config"]["seed"].get<int>(), 3);
    EXPECT_TRUE(s["config"]["noise"].get<bool>());

    std::ifstream csv(out / "cycles.csv");
    std::string header, line;
    std::getline(csv, header);
    const auto ncol = std::count(header.begin(), header.end(), ',') + 1;
    EXPECT_EQ(ncol, 14 + HCCI_NX + 6) << header;
    EXPECT_NE(header.find("c0"), std::string::npos);
    EXPECT_NE(header.find("h3"), std::string::npos);
    int rows = 0;
    while (std::getline(csv, line)) {
        ++rows;
        EXPECT_EQ(std::count(line.begin(), line.end(), ',') + 1, ncol) << "row " << rows;
    }
    EXPECT_EQ(rows, 120);
    EXPECT_TRUE(fs::exists(out / "summary_table.txt"));
}

TEST(ClosedLoopBinary, NoNoiseAndRtiModes) {
    TempDir t;
    for (const std::string mode : {"sqp", "rti"}) {
        const fs::path out = t / mode;
        ASSERT_EQ(run(binary() + " --cycles 60 --no-noise --mode " + mode + " --out '" + out.string() + "'", t / "log"), 0)
            << slurp(t / "log");
        const json s = json::parse(slurp(out / "summary.json"));
        check_summary(s, 60);
        EXPECT_FALSE(s["config"]["noise"].get<bool>());
        EXPECT_EQ(s["config"]["mode"].get<std::string>(), mode);
    }
}

TEST(ClosedLoopBinary, AllMismatchPrintsOneTable) {
    TempDir t;
    const fs::path out = t / "all";
    ASSERT_EQ(run(binary() + " --all-mismatch --cycles 20 --warmup 10 --out '" + out.string() + "'", t / "log"), 0)
        << slurp(t / "log");
    const std::string table = slurp(out / "mismatch_table.txt");
    for (const auto& name : hcci::mismatch_case_names()) {
        EXPECT_NE(table.find(name + " "), std::string::npos) << name;
        EXPECT_TRUE(fs::exists(out / name / "summary.json")) << name;
    }
    EXPECT_NE(slurp(t / "log").find("met goal"), std::string::npos);
    const json all = json::parse(slurp(out / "mismatch_summary.json"));
    EXPECT_EQ(all["cases"].size(), hcci::mismatch_case_names().size());
    EXPECT_EQ(all["case_count"].get<size_t>(), hcci::mismatch_case_names().size());
    // 20 cycles (all at 2 bar): the count is whatever the rows say, and the table states it
    int met = 0;
    for (const auto& [name, c] : all["cases"].items()) met += c["goal_met"].get<bool>() ? 1 : 0;
    EXPECT_EQ(all["goals_met"].get<int>(), met);
    EXPECT_NE(table.find(std::to_string(met) + " of 16 goals met"), std::string::npos) << table;
}

// Bad input: a message naming the flag, nonzero exit, nothing written.
TEST(ClosedLoopBinary, BadCommandLineWritesNothing) {
    TempDir t;
    // a valid JSON spec that is not the one the solver was generated from
    json other = json::parse(slurp(kSpec));
    other["description"] = "edited copy";
    std::ofstream(t / "other.json") << other.dump();
    const struct {
        std::string args, flag;
    } cases[] = {
        {"--cycles 0", "--cycles"},
        {"--cycles abc", "--cycles"},
        {"--warmup 0", "--warmup"},
        {"--seed -4", "--seed"},
        {"--mismatch no_such_case", "--mismatch"},
        {"--mode fast", "--mode"},
        {"--spec '" + (t / "missing.json").string() + "'", "--spec"},
        {"--spec '" + (t / "other.json").string() + "'", "--spec"},
        {"--training-report '" + (t / "missing.json").string() + "'", "--training-report"},
        {"--all-mismatch --mismatch nominal", "--mismatch"},
        {"--no-such-flag", "--no-such-flag"},
    };
    for (const auto& c : cases) {
        const fs::path out = t / "out";
        const int rc = run(binary() + " " + c.args + " --out '" + out.string() + "'", t / "log");
        const std::string log = slurp(t / "log");
        EXPECT_NE(rc, 0) << c.args;
        EXPECT_NE(log.find(c.flag), std::string::npos) << c.args << ": message does not name " << c.flag << ":\n" << log;
        EXPECT_FALSE(fs::exists(out)) << c.args << ": wrote " << out;
        fs::remove_all(out);  // keep the next case independent of this one's failure
    }
    // --out naming a file
    std::ofstream(t / "afile") << "x";
    EXPECT_NE(run(binary() + " --cycles 5 --out '" + (t / "afile").string() + "'", t / "log"), 0);
    EXPECT_NE(slurp(t / "log").find("--out"), std::string::npos);
}

// ---------------------------------------------------------------- plots

TEST(ClosedLoopPlots, BothFiguresWritten) {
    const std::string py = HCCI_CL_PYTHON;
    if (py.empty()) GTEST_SKIP() << "no /usr/bin/python3";
    TempDir t;
    if (run("'" + py + "' -c 'import matplotlib'", t / "log") != 0)
        GTEST_SKIP() << "matplotlib is not installed for " << py << ": " << slurp(t / "log");
    const fs::path out = t / "out";
    ASSERT_EQ(run(binary() + " --cycles 120 --out '" + out.string() + "'", t / "log"), 0) << slurp(t / "log");
    ASSERT_EQ(run("'" + py + "' '" + HCCI_CL_PLOT_SCRIPT + "' '" + out.string() + "'", t / "log"), 0) << slurp(t / "log");
    for (const char* png : {"fig3_tracking.png", "fig4_lstm_states.png"}) {
        const fs::path p = out / png;
        ASSERT_TRUE(fs::exists(p)) << p;
        EXPECT_GT(fs::file_size(p), 10000u) << p;
        std::ifstream f(p, std::ios::binary);
        char sig[8] = {};
        f.read(sig, 8);
        EXPECT_EQ(std::string(sig + 1, 3), "PNG") << p;
    }
    // bad input to the script: a folder without cycles.csv
    EXPECT_NE(run("'" + py + "' '" + HCCI_CL_PLOT_SCRIPT + "' '" + (t / "empty").string() + "'", t / "log"), 0);
}

// ---------------------------------------------------------------- performance (trained spec only)

TEST(ClosedLoopPerformance, MeetsThePapersGoalWhenTrained) {
    const auto s = spec();
    if (!s.trained) {
        std::cout << "[ INFO     ] " << s.path << ": the description says UNTRAINED, so closed-loop tracking "
                     "figures are meaningless; the performance check (" << HCCI_CL_THRESHOLDS << ") is skipped.\n";
        GTEST_SKIP() << "spec description contains UNTRAINED";
    }
    const json th = json::parse(slurp(HCCI_CL_THRESHOLDS));
    hcci_cl::Config cfg;
    cfg.cycles = th.value("cycles", 650);
    cfg.seed = th.value("seed", 1);
    cfg.mismatch = th.value("mismatch", std::string("nominal"));
    const auto res = hcci_cl::run_closed_loop(cfg, s);
    const json sum = hcci_cl::summarize(res, nullptr);
    std::cout << hcci_cl::paper_table(sum);
    EXPECT_LE(sum["imep_rmse_bar"].get<double>(), th.at("imep_rmse_bar_max").get<double>());
    EXPECT_LE(sum["ca50_rmse_cad"].get<double>(), th.at("ca50_rmse_cad_max").get<double>());
}

}  // namespace
