// The observer update and warm-up the runtime calls every cycle: they build the network input from the
// applied inputs and the previous cycle's measurements, exactly as the spec's network.inputs says.
#include <gtest/gtest.h>

#include "model_registry.hpp"
#include "test_points.hpp"

using namespace nmpcgen;

TEST(Observer, NetworkInputFollowsTheSpecEntryByEntry) {
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        const ReferenceModel ref(spec);
        const Eigen::VectorXd u = Eigen::VectorXd::LinSpaced(m.nu, 1, m.nu);        // 1, 2, ...
        const Eigen::VectorXd yp = Eigen::VectorXd::LinSpaced(m.ny, 101, 100 + m.ny);  // 101, 102, ...
        const Eigen::VectorXd v = m.network_input(u, yp);
        EXPECT_EQ(v, ref.network_input(u, yp));
        for (int i = 0; i < m.nv; ++i) {
            const auto& ni = spec.network_inputs[static_cast<size_t>(i)];
            EXPECT_EQ(v(i), ni.source == NetworkInput::Source::Output ? 101 + ni.index : 1 + ni.index);
        }
    }
}

TEST(Observer, ObserveAdvancesWithAppliedInputsAndPreviousMeasurement) {
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        const ReferenceModel ref(spec);
        std::mt19937 rng(4);
        std::uniform_real_distribution<double> U(-1, 1);
        const int T = 30;
        Eigen::MatrixXd u(T, m.nu), y(T, m.ny);
        for (int k = 0; k < T; ++k) {
            for (int i = 0; i < m.nu; ++i) u(k, i) = U(rng);
            for (int i = 0; i < m.ny; ++i) y(k, i) = spec.output_scaling.offset[static_cast<size_t>(i)] + U(rng) * spec.output_scaling.scale[static_cast<size_t>(i)];
        }
        const Eigen::MatrixXd states = m.observe_sequence(u, y);
        // reference: y(-1) is the output offset (model_init), then y(k-1) measured
        Eigen::VectorXd x = Eigen::VectorXd::Zero(m.nx), xn, yy;
        Eigen::VectorXd yprev = Eigen::Map<const Eigen::VectorXd>(spec.output_scaling.offset.data(), m.ny);
        double worst = 0;
        for (int k = 0; k < T; ++k) {
            ref.step<double>(x, ref.network_input(u.row(k).transpose(), yprev), xn, yy);
            x = xn;
            yprev = y.row(k).transpose();
            worst = std::max(worst, max_rel_dev(states.row(k).transpose(), x));
        }
        EXPECT_LE(worst, m.is_float ? 1e-5 : 1e-12);

        // warm-up over the same window starts from y(-1) = y(0) instead
        Eigen::VectorXd xw = Eigen::VectorXd::Zero(m.nx);
        yprev = y.row(0).transpose();
        for (int k = 0; k < T; ++k) {
            ref.step<double>(xw, ref.network_input(u.row(k).transpose(), yprev), xn, yy);
            xw = xn;
            yprev = y.row(k).transpose();
        }
        EXPECT_LE(max_rel_dev(m.warmup(u, y), xw), m.is_float ? 1e-5 : 1e-12);
    }
}
