// Generated C computes what the Eigen reference computes, on random networks (1 and 2 LSTM layers,
// every activation, shuffled gate orders) and on the repository's specs, and what PyTorch computed.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "model_registry.hpp"
#include "test_points.hpp"

using namespace nmpcgen;

namespace {

// Tolerances, relative to max(1, |reference|):
// double: the two implementations sum in different orders; ~100 operations each with rounding 1.1e-16
//   give ~1e-14 at worst, so 1e-12 leaves margin and still catches any wrong term (>= 1e-8 typically).
// float: weights are rounded to float (6e-8 relative) and arithmetic is single precision; through
//   7 layers and 150 recurrent steps this stays below 1e-5 for networks with gains of order 1.
double tolerance(const GeneratedModel& m) { return m.is_float ? 1e-5 : 1e-12; }

}  // namespace

TEST(GeneratedModel, AllTestSpecsAreCompiledIn) {
    // 12 random networks + 8 fixed structures (rs*: LSTM last/first/alone, two LSTMs, narrow layers; the
    // Jacobian's re-seeding) + 5 with piecewise-linear blocks (rs*_pl_*: the Jacobian cache) + the torch
    // oracle + the repository specs
    EXPECT_GE(generated_models().size(), 27u);
    int structures = 0;
    for (const GeneratedModel& m : generated_models()) structures += m.name.rfind("rs", 0) == 0;
    EXPECT_EQ(structures, 13);
}

TEST(GeneratedModel, OneStepEqualsReferenceAtRandomPoints) {
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        const ReferenceModel ref(spec);
        ASSERT_EQ(ref.nx(), m.nx);
        ASSERT_EQ(ref.nv(), m.nv);
        PointSampler pts(spec, 7);
        double worst = 0;
        for (int t = 0; t < 200; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input();
            Eigen::VectorXd xr, yr, xg, yg;
            ref.step<double>(x, v, xr, yr);
            m.step(x, v, xg, yg);
            worst = std::max({worst, max_rel_dev(xg, xr), max_rel_dev(yg, yr)});
        }
        EXPECT_LE(worst, tolerance(m));
    }
}

TEST(GeneratedModel, SequenceOf150StepsEqualsReference) {
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        const ReferenceModel ref(spec);
        PointSampler pts(spec, 11);
        Eigen::VectorXd xr = Eigen::VectorXd::Zero(m.nx), xg = xr, yr, yg, xn;
        double worst = 0;
        for (int k = 0; k < 150; ++k) {
            const Eigen::VectorXd v = pts.network_input();
            ref.step<double>(xr, v, xn, yr);
            xr = xn;
            m.step(xg, v, xn, yg);
            xg = xn;
            worst = std::max({worst, max_rel_dev(xg, xr), max_rel_dev(yg, yr)});
        }
        EXPECT_LE(worst, tolerance(m));
    }
}

TEST(GeneratedModel, StepJacAgreesWithStepOnValues) {
    // step_jac must return the very same x_next and y as step (same operations, same order)
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        PointSampler pts(spec, 3);
        for (int t = 0; t < 20; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input();
            Eigen::VectorXd x1, y1, x2, y2;
            Eigen::MatrixXd A, B, C, D;
            m.step(x, v, x1, y1);
            m.step_jac(x, v, x2, y2, A, B, C, D);
            EXPECT_EQ(max_rel_dev(x2, x1), 0.0);
            EXPECT_EQ(max_rel_dev(y2, y1), 0.0);
        }
    }
}

TEST(GeneratedModel, ANaNInputMakesEveryOutputThatDependsOnItNaNAsInPyTorch) {
    // A NaN network input (a failed sensor fed back, a corrupted packet) must not come out as a number:
    // no activation may turn it into one (PyTorch's relu(NaN) is NaN; a ReLU written s > 0 ? s : 0 gives
    // 0), and the Jacobian kernels after a ReLU, which skip the rows that are exact zeros, must not skip
    // one holding a NaN. "Depends on it": D(k, 0) or B(i, 0) nonzero at the same point with v(0) finite
    // (an LSTM that outputs its previous hidden state passes v to the next state only). step and step_jac
    // alike; their derivatives need not be NaN (relu'(NaN) is 0 here as in PyTorch's autograd).
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        PointSampler pts(spec, 4);
        const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input();
        Eigen::VectorXd x0, y0, x1, y1, x2, y2, vn = v;
        Eigen::MatrixXd A, B, C, D, An, Bn, Cn, Dn;
        m.step_jac(x, v, x0, y0, A, B, C, D);
        vn(0) = std::numeric_limits<double>::quiet_NaN();
        m.step(x, vn, x1, y1);
        m.step_jac(x, vn, x2, y2, An, Bn, Cn, Dn);
        int dependent = 0;
        for (int k = 0; k < m.ny; ++k) {
            if (D(k, 0) == 0) continue;
            ++dependent;
            EXPECT_TRUE(std::isnan(y1(k))) << "step: y[" << k << "] = " << y1(k);
            EXPECT_TRUE(std::isnan(y2(k))) << "step_jac: y[" << k << "] = " << y2(k);
        }
        for (int i = 0; i < m.nx; ++i) {
            if (B(i, 0) == 0) continue;
            ++dependent;
            EXPECT_TRUE(std::isnan(x1(i))) << "step: x_next[" << i << "] = " << x1(i);
            EXPECT_TRUE(std::isnan(x2(i))) << "step_jac: x_next[" << i << "] = " << x2(i);
        }
        EXPECT_GT(dependent, 0);
    }
}

TEST(GeneratedModel, MatchesPyTorchForwardPass) {
    // The torch oracle spec embeds torch's own float64 outputs over 150 steps of a network with two
    // stacked LSTM layers (torch.nn.LSTM num_layers=2, both biases) and tanh/relu/elu/softplus layers.
    const GeneratedModel* m = find_generated_model("torch_oracle");
    ASSERT_NE(m, nullptr);
    const Spec spec = load_or_die(m->spec_path);
    ASSERT_EQ(spec.test_vectors.size(), 1u);
    const TestVector& tv = spec.test_vectors[0];
    ASSERT_GE(tv.inputs.size(), 100u);
    Eigen::VectorXd x = Eigen::VectorXd::Zero(m->nx), xn, y;
    double worst = 0;
    for (size_t k = 0; k < tv.inputs.size(); ++k) {
        const Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(tv.inputs[k].data(), m->nv);
        m->step(x, v, xn, y);
        x = xn;
        const Eigen::VectorXd yt = Eigen::Map<const Eigen::VectorXd>(tv.outputs[k].data(), m->ny);
        worst = std::max(worst, max_rel_dev(y, yt));
    }
    // torch sums with BLAS in another order: same 1e-12 argument as above
    EXPECT_LE(worst, 1e-12);
}

TEST(GeneratedModel, HcciSpecHasThePapersStructure) {
    const GeneratedModel* m = find_generated_model("hcci");
    ASSERT_NE(m, nullptr);
    EXPECT_EQ(m->nx, 8);  // 4 cell + 4 hidden states
    EXPECT_EQ(m->nv, 5);  // imep(k-1), ca50(k-1), doi_fuel, doi_water, nvo
    EXPECT_EQ(m->ny, 4);
    EXPECT_EQ(m->nu, 3);
}
