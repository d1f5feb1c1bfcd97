// The merit line search of docs/formulation.md ("Globalisation"), on the reference solver (the generated
// solver follows it iterate by iterate: `nmpcgen verify`). The predicted reduction is that of the merit
// function itself (least-squares model decrease plus the change of the linearised output rows' penalties),
// and a prediction at rounding level ends the solve as converged. The former rule compared φ with
// |gᵀd + ½dᵀHd| of the least-squares part only: with a soft bound active that part grows while the penalty
// falls, and near convergence every trial was rejected (MINSTEP).
//
// The problem: specs/hcci.json (the trained network, where a third of the closed-loop solves ended in
// MINSTEP: its NOx is minimised towards the soft lower bound 0, and doi_water often sits on its bound)
// controlling its own network for 60 cycles with IMEP reference steps. The untrained network of
// test_reference_solver.cpp hardly reacts to its inputs, so its soft bounds are either inactive or out of
// reach. If the example is retrained, the counts of the former rule below may need re-measuring.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "pipeline.hpp"
#include "reference_solver.hpp"

using namespace nmpcgen;

namespace {

// specs/hcci.json with its former mpc tuning (until 2026-12-23): the soft NOx >= 0 bound, which the
// network's negative low-load NOx predictions keep active, NOx weight 0.05, CA50 weight 0.5, no
// disturbance estimate. Those active soft bounds made the line search's hard cases, which these tests
// count; the current spec has almost none of them.
const Spec& trained_spec() {
    static const Spec spec = [] {
        std::ifstream f(NMPCGEN_SOURCE_DIR "/specs/hcci.json");
        std::stringstream ss;
        ss << f.rdbuf();
        nlohmann::json j = nlohmann::json::parse(ss.str());
        j["mpc"].erase("disturbance");
        for (auto& o : j["mpc"]["outputs"]) {
            if (o["signal"] == "ca50") o["weight"] = 0.5;
            if (o["signal"] == "nox") {
                o["weight"] = 0.05;
                o["lower"] = 0.0;
                o["upper"] = 300.0;
                o["zl"] = 10.0;
                o["Zl"] = 100.0;
            }
        }
        Diagnostics d;
        auto s = load_spec_text(j.dump(), d);
        if (!s) throw std::runtime_error(d.text());
        return *s;
    }();
    return spec;
}

// The former acceptance rule replayed on a recorded iteration: is there an α = 1, ½, … (at most
// max_line_search_steps tries) with φ(α) ≤ φ(0) − 1e-4·α·|gᵀd + ½dᵀHd|?
bool former_rule_accepts(const ReferenceSolver& s, const RefIteration& it) {
    Eigen::MatrixXd step(s.N(), s.nu());
    for (int i = 0; i < s.N(); ++i) step.row(i) = it.qp_solution.du[i].transpose();
    double alpha = 1;
    for (int t = 0; t < s.options.max_line_search_steps; ++t, alpha /= 2) {
        const double phi = s.merit(it.dU + alpha * step, it.mu_h);
        if (std::isfinite(phi) && phi <= it.merit_0 - 1e-4 * alpha * std::abs(it.model_decrease)) return true;
    }
    return false;
}

struct LoopCounts {
    int solves = 0, minstep = 0, success = 0, former_minstep = 0, steps = 0, converged_by_prediction = 0;
};

// The closed loop on the model; every solve checked as it goes. line_search_steps: the trials per line
// search (the spec's own when 0).
LoopCounts closed_loop(int max_iterations, int cycles, bool allow_minstep, int line_search_steps) {
    const Spec& spec = trained_spec();
    ReferenceSolver s(spec);
    s.options.max_sqp_iterations = max_iterations;
    if (line_search_steps > 0) s.options.max_line_search_steps = line_search_steps;
    const ReferenceModel& m = s.model();
    // start: the model run for 10 cycles on constant mid-range inputs from the output offsets
    Eigen::VectorXd x = Eigen::VectorXd::Zero(m.nx()), xn, y;
    Eigen::VectorXd yprev = Eigen::Map<const Eigen::VectorXd>(spec.output_scaling.offset.data(), m.ny());
    Eigen::VectorXd u = Eigen::Vector3d(0.9, 0.2, 210.0);
    for (int k = 0; k < 10; ++k) {
        m.step<double>(x, m.network_input(u, yprev), xn, y);
        x = xn;
        yprev = y;
    }
    LoopCounts n;
    for (int c = 0; c < cycles; ++c) {
        SCOPED_TRACE("cycle " + std::to_string(c));
        Eigen::VectorXd ref = Eigen::VectorXd::Zero(m.ny());
        const double imep_steps[] = {3.0, 4.5, 2.0, 3.5};
        ref(0) = imep_steps[(c / 15) % 4];
        ref(1) = 6.0;  // CA50; NOx reference 0 (minimised), MPRR unweighted
        s.set_reference_all(ref);
        s.set_initial_state(x, yprev, u);
        const RefResult r = s.solve();
        ++n.solves;
        n.minstep += r.status == RefStatus::MinStep;
        n.success += r.status == RefStatus::Success;
        EXPECT_TRUE(r.status == RefStatus::Success || r.status == RefStatus::MaxIter || (allow_minstep && r.status == RefStatus::MinStep))
            << to_string(r.status);
        if (r.status == RefStatus::MinStep) {
            // the prediction is right, only the trial steps were too long: continuing the halvings to
            // 2^-24 finds the predicted descent (the Gauss-Newton model lacks curvature that φ has)
            const RefIteration& it = r.iterations.back();
            Eigen::MatrixXd step(s.N(), s.nu());
            for (int i = 0; i < s.N(); ++i) step.row(i) = it.qp_solution.du[i].transpose();
            bool descent = false;
            for (double alpha = std::ldexp(1.0, -s.options.max_line_search_steps); alpha >= std::ldexp(1.0, -24) && !descent; alpha /= 2)
                descent = s.merit(it.dU + alpha * step, it.mu_h) <= it.merit_0 - 1e-4 * alpha * it.predicted_decrease;
            EXPECT_TRUE(descent);
        }
        // the former rule, replayed on this solve's iterations up to the first it would have rejected
        for (const RefIteration& it : r.iterations) {
            if (it.mu_h == 0) break;  // converged by stationarity: no line search under either rule
            if (!former_rule_accepts(s, it)) {
                ++n.former_minstep;
                break;
            }
        }
        // every step decreases φ by at least the Armijo fraction of a positive predicted reduction; a
        // solve ends without a step only when the prediction is at rounding level
        for (const RefIteration& it : r.iterations) {
            if (it.mu_h == 0) continue;  // converged by stationarity
            if (it.alpha == 0 && it.line_search_trials > 0) continue;  // MINSTEP, checked above
            if (it.alpha == 0) {
                ++n.converged_by_prediction;
                EXPECT_LE(it.predicted_decrease, s.merit_resolution(it.merit_0));
                EXPECT_EQ(r.status, RefStatus::Success);
                continue;
            }
            ++n.steps;
            EXPECT_LT(it.merit_accepted, it.merit_0 - s.merit_resolution(it.merit_0));
            // the Armijo test holds for the first max_line_search_steps trials; the extra trials (kinks)
            // and the full-step probe of a prediction below minus the resolution take plain decrease
            if (it.line_search_trials <= s.options.max_line_search_steps && it.predicted_decrease > s.merit_resolution(it.merit_0))
                EXPECT_LE(it.merit_accepted, it.merit_0 - 1e-4 * it.alpha * it.predicted_decrease);
        }
        // so the returned plan is no worse than the one the solve started from (all output rows are
        // soft, so the cost is φ); 1e-12 relative for the clamping and re-simulation of the returned plan
        EXPECT_LE(r.cost, r.iterations.front().merit_0 * (1 + 1e-12));
        // the model is the plant
        u = r.u.row(0).transpose();
        m.step<double>(x, m.network_input(u, yprev), xn, y);
        x = xn;
        yprev = y;
    }
    std::printf("max_iterations %d, %d trials per line search, %d solves: MINSTEP %d (former rule: %d), SUCCESS %d; %d steps, %d ended "
                "by the prediction\n",
                max_iterations, s.options.max_line_search_steps, n.solves, n.minstep, n.former_minstep, n.success, n.steps,
                n.converged_by_prediction);
    return n;
}

}  // namespace

TEST(MeritLineSearch, SpecIterationsNoLongerEndInMinstep) {
    // the spec's 3 iterations with the default 8 trials (steps down to 2^-7): no MINSTEP (measured: the
    // former rule stops in 6 of the 60 solves)
    const LoopCounts n = closed_loop(3, 60, false, 8);
    EXPECT_EQ(n.minstep, 0);
    EXPECT_GE(n.former_minstep, 3);
}

TEST(MeritLineSearch, TheSpecsFourTrialsStopOnlyWhereTheDescentIsShorterThanAnEighth) {
    // specs/hcci.json limits the line search to 4 trials (steps down to 1/8) for the real-time budget
    // (docs/performance.md, "Where the time goes"): a solve may then end in MINSTEP, and closed_loop checks
    // that each of those is the short-step kind, the predicted descent there within a shorter step.
    // Measured 6 MINSTEP of the 60 solves; at most 10 % allowed (the example's closed loop: 2 of 650).
    ASSERT_EQ(trained_spec().mpc->solver.max_line_search_steps, 4);
    const LoopCounts n = closed_loop(3, 60, true, 0);
    EXPECT_LE(n.minstep, n.solves / 10);
}

TEST(MeritLineSearch, RunsToConvergenceWithActiveSoftBounds) {
    // Up to 30 iterations to the spec's tolerances (1e-6): measured 44 SUCCESS (2 of them ended by the
    // prediction) and 15 MINSTEP, where the former rule stops in MINSTEP in 24. The MINSTEPs left are
    // genuine (see closed_loop): the predicted descent is there, within steps shorter than 2^-8.
    const LoopCounts n = closed_loop(30, 60, true, 8);
    EXPECT_GE(n.converged_by_prediction, 1);
    EXPECT_GE(n.success, n.solves / 2);
    EXPECT_LT(n.minstep, n.former_minstep);
}
