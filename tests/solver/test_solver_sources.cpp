// The algorithm sources of solver/ compiled and run without any spec: each QP method in double and
// float, instantiated by a hand-written configuration (instance_config.h.in) with a one-state linear
// model x+ = x / 2 + u, y = x+, horizon 4, the input in [-1, 1] (hard) and y <= 0.8 (soft, Zu = 1e4).
// On this linear model Gauss-Newton is exact, so SQP and RTI reach the OCP's solution, which is known
// in closed form; the rate weight 1e-6 moves it by less than 1e-5. Tolerances: 1e-5 in double, 1e-3
// in float (its QP tolerance is 1e-5, the data rounded to 6e-8).
#include <gtest/gtest.h>

#include <string>

#include "instance_registry.hpp"

namespace {

double tolerance(const SolverInstance& s) { return s.is_float ? 1e-3 : 1e-5; }

void expect_plan(const SolverInstance& s, double x0, double y_ref, int rti, const double expected[4]) {
    double u[4];
    const int status = s.solve(x0, y_ref, rti, u);
    EXPECT_EQ(std::string(s.status_string(status)), "SUCCESS") << s.name << (rti ? " RTI" : " SQP");
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(u[i], expected[i], tolerance(s)) << s.name << (rti ? " RTI" : " SQP") << " u[" << i << "]";
}

}  // namespace

TEST(SolverSources, EveryMethodIsInstantiatedInBothPrecisions) {
    int count = 0;
    for (const char* method : {"riccati", "condensed", "active_set"})
        for (bool is_float : {false, true})
            for (const auto& s : solver_instances())
                if (s.method == method && s.is_float == is_float) ++count;
    EXPECT_EQ(count, 6);
}

TEST(SolverSources, TracksAnUnconstrainedReferenceExactly) {
    // y_0 = u_0 = 0.6; then y_i = 0.3 + u_i = 0.6
    const double expected[4] = {0.6, 0.3, 0.3, 0.3};
    for (const auto& s : solver_instances()) {
        expect_plan(s, 0, 0.6, 0, expected);
        expect_plan(s, 0, 0.6, 1, expected);
    }
}

TEST(SolverSources, HardInputBoundsHoldExactly) {
    // y_ref = -2 is out of reach: every u_i sits at its bound -1 with a positive multiplier
    // (y_i = -1, -1.5, -1.75, -1.875), and the returned plan is inside the hardware bounds
    const double expected[4] = {-1, -1, -1, -1};
    for (const auto& s : solver_instances()) {
        expect_plan(s, 0, -2, 0, expected);
        expect_plan(s, 0, -2, 1, expected);
        double u[4];
        s.solve(0, -2, 0, u);
        for (double ui : u) EXPECT_GE(ui, -1.0) << s.name;
    }
}

TEST(SolverSources, SoftOutputBoundBalancesItsPenaltyAgainstTheCost) {
    // y_ref = 1.5 above the soft bound 0.8: (y - 1.5)^2 + Zu/2 (y - 0.8)^2 is least at
    // y = (3 + 0.8 Zu) / (2 + Zu) = 8003 / 10002 at every stage; u_0 = y, u_i = y / 2
    const double y = 8003.0 / 10002.0;
    const double expected[4] = {y, y / 2, y / 2, y / 2};
    for (const auto& s : solver_instances()) expect_plan(s, 0, 1.5, 0, expected);
}

TEST(SolverSources, StatusNamesAreTheEnumerators) {
    for (const auto& s : solver_instances()) {
        EXPECT_EQ(std::string(s.status_string(s.success)), "SUCCESS");
        EXPECT_EQ(std::string(s.status_string(s.minstep)), "MINSTEP");
        EXPECT_EQ(std::string(s.status_string(6)), "UNKNOWN");
    }
}
