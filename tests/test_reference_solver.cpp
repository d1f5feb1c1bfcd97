// The reference solver of docs/formulation.md: its QP solver meets the KKT conditions of random OCP QPs
// and equals a dense direct solve where there are no inequalities; its SQP on the HCCI spec converges to
// a point that satisfies the NLP's KKT conditions (checked with finite differences, independently of
// the solver's own multipliers); warm start, shift, RTI and the safety fallback behave as specified.
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <random>
#include <set>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "pipeline.hpp"
#include "reference_solver.hpp"

using namespace nmpcgen;

namespace {

// ===================================================================================================
// Random OCP QPs

struct QpShape {
    int N, nz, nu, ng;
    double p_lower = 0.7, p_upper = 0.7, p_soft = 0.3;
};

Eigen::MatrixXd randn(std::mt19937& g, int r, int c) {
    std::normal_distribution<double> n(0.0, 1.0);
    Eigen::MatrixXd m(r, c);
    for (int i = 0; i < r; ++i)
        for (int j = 0; j < c; ++j) m(i, j) = n(g);
    return m;
}
Eigen::VectorXd randn(std::mt19937& g, int n) { return randn(g, n, 1); }
double uni(std::mt19937& g, double a, double b) { return std::uniform_real_distribution<double>(a, b)(g); }
bool coin(std::mt19937& g, double p) { return uni(g, 0, 1) < p; }

// A positive definite Hessian with eigenvalues from about 0.1 to a few units.
Eigen::MatrixXd random_pd(std::mt19937& g, int n) {
    const Eigen::MatrixXd M = randn(g, n, n);
    return M.transpose() * M / n + 0.1 * Eigen::MatrixXd::Identity(n, n);
}

// Random dynamics (spectral radius around 0.9, so long horizons stay well scaled), PD stage Hessians,
// rows of random C, D whose bounds are placed around a random feasible trajectory with half-widths in
// [0, 0.5]: the unconstrained optimum lies far outside, so many sides end up active.
RefQp random_qp(std::mt19937& g, const QpShape& s) {
    RefQp qp;
    qp.resize(s.N, s.nz, s.nu, s.ng);
    qp.dz0 = randn(g, s.nz);
    Eigen::VectorXd zf = qp.dz0;  // the feasible trajectory the bounds are built around
    for (int i = 0; i < s.N; ++i) {
        qp.A[i] = 0.9 * randn(g, s.nz, s.nz) / std::sqrt(static_cast<double>(s.nz));
        qp.B[i] = randn(g, s.nz, s.nu);
        qp.b[i] = 0.1 * randn(g, s.nz);
        const Eigen::MatrixXd H = random_pd(g, s.nz + s.nu);
        qp.Q[i] = H.topLeftCorner(s.nz, s.nz);
        qp.S[i] = H.bottomLeftCorner(s.nu, s.nz);
        qp.R[i] = H.bottomRightCorner(s.nu, s.nu);
        qp.q[i] = 3.0 * randn(g, s.nz);
        qp.r[i] = 3.0 * randn(g, s.nu);
        qp.C[i] = randn(g, s.ng, s.nz);
        qp.D[i] = randn(g, s.ng, s.nu);
        const Eigen::VectorXd uf = 0.3 * randn(g, s.nu);
        const Eigen::VectorXd v = qp.C[i] * zf + qp.D[i] * uf;
        for (int k = 0; k < s.ng; ++k) {
            qp.has_lower[i][k] = coin(g, s.p_lower);
            qp.has_upper[i][k] = coin(g, s.p_upper);
            qp.lg[i](k) = v(k) - uni(g, 0.0, 0.5);
            qp.ug[i](k) = v(k) + uni(g, 0.0, 0.5);
            if (coin(g, s.p_soft)) {
                qp.soft[i][k] = true;
                // some soft rows are pure L1 (Z = 0) or pure L2 (z = 0)
                qp.zl[i](k) = coin(g, 0.8) ? uni(g, 0.1, 5) : 0.0;
                qp.zu[i](k) = coin(g, 0.8) ? uni(g, 0.1, 5) : 0.0;
                qp.Zl[i](k) = qp.zl[i](k) == 0 || coin(g, 0.7) ? uni(g, 0.5, 20) : 0.0;
                qp.Zu[i](k) = qp.zu[i](k) == 0 || coin(g, 0.7) ? uni(g, 0.5, 20) : 0.0;
                // soft rows may even be violated by the feasible trajectory
                if (coin(g, 0.3)) { qp.lg[i](k) += 1.0; qp.ug[i](k) = std::max(qp.ug[i](k), qp.lg[i](k)); }
            }
        }
        zf = qp.A[i] * zf + qp.B[i] * uf + qp.b[i];
    }
    qp.Q_N = random_pd(g, s.nz);
    qp.q_N = 3.0 * randn(g, s.nz);
    return qp;
}

// The equality-constrained QP (no rows) solved independently: eliminate dz by the dynamics
// (dz = Φ + Γ·w, w = all du), solve the condensed normal equations with a dense LDLT, and recover the
// dynamics multipliers by the backward recursion pi_{i-1} = Q_i dz_i + S_iᵀdu_i + q_i + A_iᵀpi_i.
RefQpSolution dense_condensed_solve(const RefQp& p) {
    const int N = p.N, nz = p.nz, nu = p.nu, nw = N * nu;
    std::vector<Eigen::MatrixXd> Gam(N + 1, Eigen::MatrixXd::Zero(nz, nw));
    std::vector<Eigen::VectorXd> Phi(N + 1);
    Phi[0] = p.dz0;
    for (int i = 0; i < N; ++i) {
        Gam[i + 1] = p.A[i] * Gam[i];
        Gam[i + 1].middleCols(i * nu, nu) += p.B[i];
        Phi[i + 1] = p.A[i] * Phi[i] + p.b[i];
    }
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(nw, nw);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(nw);
    for (int i = 0; i < N; ++i) {
        Eigen::MatrixXd T(nz + nu, nw);
        T.topRows(nz) = Gam[i];
        T.bottomRows(nu).setZero();
        T.bottomRows(nu).middleCols(i * nu, nu).setIdentity();
        Eigen::MatrixXd Hi(nz + nu, nz + nu);
        Hi << p.Q[i], p.S[i].transpose(), p.S[i], p.R[i];
        Eigen::VectorXd t0(nz + nu), gi(nz + nu);
        t0 << Phi[i], Eigen::VectorXd::Zero(nu);
        gi << p.q[i], p.r[i];
        H += T.transpose() * Hi * T;
        g += T.transpose() * (Hi * t0 + gi);
    }
    H += Gam[N].transpose() * p.Q_N * Gam[N];
    g += Gam[N].transpose() * (p.Q_N * Phi[N] + p.q_N);
    const Eigen::VectorXd w = H.ldlt().solve(-g);
    RefQpSolution s;
    for (int i = 0; i <= N; ++i) s.dz.push_back(Phi[i] + Gam[i] * w);
    for (int i = 0; i < N; ++i) s.du.push_back(w.segment(i * nu, nu));
    s.pi.assign(N, Eigen::VectorXd::Zero(nz));
    s.pi[N - 1] = p.Q_N * s.dz[N] + p.q_N;
    for (int i = N - 1; i >= 1; --i)
        s.pi[i - 1] = p.Q[i] * s.dz[i] + p.S[i].transpose() * s.du[i] + p.q[i] + p.A[i].transpose() * s.pi[i];
    return s;
}

double rel_dev(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    if (a.size() == 0) return 0.0;
    return ((a - b).array().abs() / b.array().abs().max(1.0)).maxCoeff();
}

bool all_finite(const RefQpSolution& s) {
    bool ok = true;
    for (const auto* list : {&s.dz, &s.du, &s.lam_lg, &s.lam_ug, &s.sl, &s.su, &s.pi})
        for (const Eigen::VectorXd& v : *list) ok = ok && v.allFinite();
    return ok;
}

constexpr double kQpTol = 1e-10;

}  // namespace

// ---------------------------------------------------------------------------------------------------

TEST(ReferenceQp, RandomQpsMeetTheirKktConditions) {
    // Interior-point tolerance 1e-10 on every residual and on μ. The KKT helper measures from the
    // returned point alone: stationarity and primal feasibility are the IPM's own residuals (≤ 1e-10,
    // stated 1e-9); complementarity |λ·margin| = |λ·t + λ·r_primal| is ≤ m·μ plus λ·1e-10 with λ = O(10),
    // stated 1e-8; dual feasibility holds exactly for row multipliers (λ > 0 in the IPM) and up to the
    // dual residual for the slack-bound multipliers rebuilt from slack stationarity.
    std::mt19937 g(42);
    int solved = 0, active_sides = 0, soft_used = 0;
    for (int N : {1, 2, 3, 5, 8, 13, 21, 30})
        for (int rep = 0; rep < 3; ++rep) {
            const QpShape shape{N, 2 + rep * 2, 1 + rep, 1 + 2 * rep};
            const RefQp qp = random_qp(g, shape);
            const RefQpSolution s = solve_reference_qp(qp, kQpTol, 100);
            SCOPED_TRACE("N=" + std::to_string(N) + " rep=" + std::to_string(rep));
            ASSERT_EQ(s.status, REF_QP_SUCCESS);
            EXPECT_LE(std::max({s.res_dual, s.res_primal, s.res_dynamics, s.mu}), kQpTol);  // its stopping rule
            const RefQpKkt k = qp_kkt_residuals(qp, s);
            EXPECT_LE(k.stationarity, 1e-9);
            EXPECT_LE(k.primal, 1e-9);
            EXPECT_LE(k.dual, 1e-9);
            EXPECT_LE(k.complementarity, 1e-8);
            ++solved;
            for (int i = 0; i < N; ++i)
                for (int r = 0; r < shape.ng; ++r) {
                    active_sides += (s.lam_lg[i](r) > 1e-6) + (s.lam_ug[i](r) > 1e-6);
                    soft_used += qp.soft[i][r] && (s.sl[i](r) > 1e-6 || s.su[i](r) > 1e-6);
                }
        }
    EXPECT_EQ(solved, 24);
    // the set exercises the inequalities: many sides active, many soft slacks in use
    EXPECT_GT(active_sides, 50);
    EXPECT_GT(soft_used, 10);
}

TEST(ReferenceQp, WeaklyActiveAndDuplicatedRowsStillMeetKkt) {
    // Degenerate QPs: (a) bounds placed exactly at the unconstrained optimum (active with zero
    // multiplier: strict complementarity fails), (b) an active row repeated (multipliers not unique).
    // The optimum is unchanged by (a): the solution equals the unconstrained one to 1e-4 (without strict
    // complementarity, slack and multiplier of a weakly active side both shrink like √μ = 1e-5, so the
    // primal error is O(√μ) times the problem's sensitivities, O(1..10)).
    std::mt19937 g(7);
    for (int N : {1, 4, 12}) {
        SCOPED_TRACE("N=" + std::to_string(N));
        QpShape shape{N, 3, 2, 0};
        RefQp free_qp = random_qp(g, shape);
        const RefQpSolution ref = dense_condensed_solve(free_qp);
        // (a) each stage: two rows, lower side at the optimum's value, upper side well above
        RefQp qp = free_qp;
        qp.ng = 3;
        for (int i = 0; i < N; ++i) {
            qp.C[i] = randn(g, 3, shape.nz);
            qp.D[i] = randn(g, 3, shape.nu);
            qp.C[i].row(2) = qp.C[i].row(0);  // (b) row 2 duplicates row 0
            qp.D[i].row(2) = qp.D[i].row(0);
            const Eigen::VectorXd v = qp.C[i] * ref.dz[i] + qp.D[i] * ref.du[i];
            qp.lg[i] = v;
            qp.ug[i] = v.array() + 1.0;
            qp.has_lower[i] = {true, true, true};
            qp.has_upper[i] = {true, false, true};
            qp.soft[i] = {false, false, false};
            qp.zl[i] = qp.zu[i] = qp.Zl[i] = qp.Zu[i] = Eigen::VectorXd::Zero(3);
        }
        const RefQpSolution s = solve_reference_qp(qp, kQpTol, 100);
        ASSERT_EQ(s.status, REF_QP_SUCCESS);
        const RefQpKkt k = qp_kkt_residuals(qp, s);
        EXPECT_LE(k.max(), 1e-8);
        for (int i = 0; i <= N; ++i) EXPECT_LE(rel_dev(s.dz[i], ref.dz[i]), 1e-4);
        for (int i = 0; i < N; ++i) EXPECT_LE(rel_dev(s.du[i], ref.du[i]), 1e-4);
        // the objective is first-order insensitive to that error (the weakly active multipliers are 0)
        const double f = qp_objective(qp, s), f_ref = qp_objective(free_qp, ref);
        EXPECT_LE(std::abs(f - f_ref), 1e-9 * std::max(1.0, std::abs(f_ref)));
    }
}

TEST(ReferenceQp, WithoutInequalitiesEqualsDenseLdltOfTheCondensedProblem) {
    // No rows: the KKT system is linear and one Newton step solves it; both solves are direct and agree
    // to rounding (relative to max(1, |value|), 1e-9). Loose bounds (never active, 10³ away) move the
    // solution only by the barrier term, λ ≈ μ/10³: below 1e-9 too.
    std::mt19937 g(3);
    for (int N : {1, 2, 5, 10, 30}) {
        SCOPED_TRACE("N=" + std::to_string(N));
        RefQp qp = random_qp(g, {N, 4, 2, 0});
        const RefQpSolution ref = dense_condensed_solve(qp);
        const RefQpSolution s = solve_reference_qp(qp, kQpTol, 100);
        ASSERT_EQ(s.status, REF_QP_SUCCESS);
        EXPECT_EQ(s.iterations, 1);
        for (int i = 0; i <= N; ++i) EXPECT_LE(rel_dev(s.dz[i], ref.dz[i]), 1e-9);
        for (int i = 0; i < N; ++i) EXPECT_LE(rel_dev(s.du[i], ref.du[i]), 1e-9);
        for (int i = 0; i < N; ++i) EXPECT_LE(rel_dev(s.pi[i], ref.pi[i]), 1e-9);

        RefQp loose = qp;
        loose.ng = 2;
        for (int i = 0; i < N; ++i) {
            loose.C[i] = randn(g, 2, 4) * 0.01;
            loose.D[i] = randn(g, 2, 2) * 0.01;
            loose.lg[i] = Eigen::VectorXd::Constant(2, -1e3);
            loose.ug[i] = Eigen::VectorXd::Constant(2, 1e3);
            loose.has_lower[i] = loose.has_upper[i] = {true, true};
            loose.soft[i] = {false, true};
            loose.zl[i] = loose.zu[i] = loose.Zl[i] = loose.Zu[i] = Eigen::VectorXd::Ones(2);
        }
        const RefQpSolution sl = solve_reference_qp(loose, kQpTol, 100);
        ASSERT_EQ(sl.status, REF_QP_SUCCESS);
        for (int i = 0; i < N; ++i) EXPECT_LE(rel_dev(sl.du[i], ref.du[i]), 1e-9);
    }
}

TEST(ReferenceQp, ContradictoryHardBoundsAreInfeasible) {
    // A hard row with lower 1 > upper −1 cannot hold: status 7 after the phase-1 check, finite numbers.
    std::mt19937 g(11);
    RefQp qp = random_qp(g, {4, 3, 2, 2, 0.0, 0.0, 0.0});
    qp.has_lower[2][1] = qp.has_upper[2][1] = true;
    qp.lg[2](1) = 1.0;
    qp.ug[2](1) = -1.0;
    const RefQpSolution s = solve_reference_qp(qp, 1e-8, 30);
    EXPECT_EQ(s.status, REF_QP_INFEASIBLE);
    EXPECT_TRUE(all_finite(s));
    // the same row made soft is feasible: the slacks take up exactly the gap of 2 (in normalised units)
    qp.soft[2][1] = true;
    qp.zl[2](1) = qp.zu[2](1) = 1.0;
    qp.Zl[2](1) = qp.Zu[2](1) = 1.0;
    const RefQpSolution t = solve_reference_qp(qp, kQpTol, 100);
    ASSERT_EQ(t.status, REF_QP_SUCCESS);
    EXPECT_LE(qp_kkt_residuals(qp, t).max(), 1e-8);
    EXPECT_NEAR(t.sl[2](1) + t.su[2](1), 2.0, 1e-8);
}

TEST(ReferenceQp, UnreachableStateBoundIsInfeasibleThroughTheDynamics) {
    // dz⁺ = dz + du, |du| ≤ 0.1 (hard), dz_0 = 0, and a hard row dz_3 ≥ 1 at stage 3: each row is
    // satisfiable alone, the horizon is not (dz_3 ≤ 0.3). Status 7 with finite numbers (the returned
    // point is a least-violation point; here it is not unique: violating a du bound by ε buys ε on dz_3).
    const int N = 5;
    RefQp qp;
    qp.resize(N, 1, 1, 2);
    for (int i = 0; i < N; ++i) {
        qp.A[i](0, 0) = 1; qp.B[i](0, 0) = 1;
        qp.Q[i](0, 0) = 1; qp.R[i](0, 0) = 1;
        qp.D[i](0, 0) = 1; qp.lg[i](0) = -0.1; qp.ug[i](0) = 0.1;  // row 0: the input
        qp.has_lower[i][0] = qp.has_upper[i][0] = true;
        qp.C[i](1, 0) = 1;                                          // row 1: the state
    }
    qp.Q_N(0, 0) = 1;
    qp.has_lower[3][1] = true;
    qp.lg[3](1) = 1.0;
    const RefQpSolution s = solve_reference_qp(qp, 1e-8, 30);
    EXPECT_EQ(s.status, REF_QP_INFEASIBLE);
    EXPECT_TRUE(all_finite(s));
    // soft, it is feasible: the slack is the violation 1 − 0.3 when the penalty dominates the cost
    qp.soft[3][1] = true;
    qp.zl[3](1) = 100;
    const RefQpSolution t = solve_reference_qp(qp, kQpTol, 100);
    ASSERT_EQ(t.status, REF_QP_SUCCESS);
    EXPECT_LE(qp_kkt_residuals(qp, t).max(), 1e-8);
    EXPECT_NEAR(t.sl[3](1), 0.7, 1e-8);
    EXPECT_NEAR(t.dz[3](0), 0.3, 1e-8);
}

TEST(ReferenceQp, KktHelperSeesAWrongSolution) {
    // The helper is used on both solvers' output, so it must not pass a perturbed solution.
    std::mt19937 g(5);
    const RefQp qp = random_qp(g, {6, 3, 2, 2});
    RefQpSolution s = solve_reference_qp(qp, kQpTol, 100);
    ASSERT_EQ(s.status, REF_QP_SUCCESS);
    ASSERT_LE(qp_kkt_residuals(qp, s).max(), 1e-8);
    RefQpSolution a = s; a.du[2](0) += 1e-3;
    EXPECT_GT(qp_kkt_residuals(qp, a).stationarity, 1e-5);
    EXPECT_GT(qp_kkt_residuals(qp, a).primal, 1e-5);  // the dynamics no longer hold
    RefQpSolution b = s; b.pi[1](0) += 1e-3;
    EXPECT_GT(qp_kkt_residuals(qp, b).stationarity, 1e-5);
    RefQpSolution c = s; for (auto& l : c.lam_lg) l.array() += 1e-3;
    EXPECT_GT(qp_kkt_residuals(qp, c).max(), 1e-5);
}

TEST(ReferenceQp, InconsistentSizesAreRejected) {
    std::mt19937 g(1);
    RefQp qp = random_qp(g, {3, 2, 1, 1});
    qp.B[1] = Eigen::MatrixXd::Zero(2, 2);
    EXPECT_THROW(solve_reference_qp(qp, 1e-8, 30), std::invalid_argument);
}

// ===================================================================================================
// The NMPC on the HCCI spec

namespace {

const char* const kMpcSection = R"({"horizon": 3,
  "outputs": [{"signal":"imep","weight":3.0,"reference":3.0,"lower":1.0,"upper":6.0,"soft":true,"zl":10,"zu":10,"Zl":100,"Zu":100},
              {"signal":"ca50","weight":0.5,"reference":6.0,"lower":0.0,"upper":17.0,"soft":true,"zl":10,"zu":10,"Zl":100,"Zu":100},
              {"signal":"nox","weight":0.001,"reference":0.0,"upper":300.0,"soft":true,"zu":10,"Zu":100},
              {"signal":"mprr","upper":15.0,"soft":false}],
  "inputs": [{"signal":"doi_fuel","weight":0.001,"lower":0.0,"upper":1.5,"rate_weight":0.1,"rate_lower":-0.3,"rate_upper":0.3},
             {"signal":"doi_water","weight":0.001,"lower":0.0,"upper":1.0,"rate_weight":0.1},
             {"signal":"nvo","lower":150.0,"upper":360.0,"rate_weight":0.1}],
  "solver": {"mode":"sqp","max_iterations":3,"globalization":"merit_backtracking"}})";

nlohmann::json hcci_json() {
    std::ifstream f(NMPCGEN_HCCI_TEST_SPEC);  // the paper's structure with fixed seeded weights (see tests/CMakeLists.txt)
    nlohmann::json j = nlohmann::json::parse(f);
    j["mpc"] = nlohmann::json::parse(kMpcSection);
    return j;
}

const Spec& hcci_spec() {
    static const Spec spec = [] {
        Diagnostics d;
        auto s = load_spec_text(hcci_json().dump(), d);
        if (!s) throw std::runtime_error(d.text());
        return *s;
    }();
    return spec;
}

const int kFuel = 0, kWater = 1, kNvo = 2;        // inputs
const int kImep = 0, kCa50 = 1, kNox = 2, kMprr = 3;  // outputs

// A plausible operating point: the observer (the model itself) run for 10 cycles from rest on constant
// mid-range inputs, starting from y_prev = the output offsets (what the runtime's model_init does).
struct OperatingPoint {
    Eigen::VectorXd x, y_prev, u_prev;
};
OperatingPoint operating_point(const ReferenceModel& m) {
    OperatingPoint op;
    op.x = Eigen::VectorXd::Zero(m.nx());
    op.y_prev = Eigen::Map<const Eigen::VectorXd>(hcci_spec().output_scaling.offset.data(), m.ny());
    op.u_prev = Eigen::Vector3d(0.9, 0.5, 210.0);
    Eigen::VectorXd xn, y;
    for (int k = 0; k < 10; ++k) {
        m.step<double>(op.x, m.network_input(op.u_prev, op.y_prev), xn, y);
        op.x = xn;
        op.y_prev = y;
    }
    return op;
}

ReferenceSolver make_solver() {
    ReferenceSolver s(hcci_spec());
    const OperatingPoint op = operating_point(s.model());
    s.set_initial_state(op.x, op.y_prev, op.u_prev);
    return s;
}

// Run to convergence: many iterations, tight tolerances (the QP tolerance is two orders below the
// SQP's so that ‖H d‖ measures the NLP, not the QP solver's error).
void converge_options(ReferenceSolver& s) {
    s.options.max_sqp_iterations = 100;
    s.options.tol_stationarity = 1e-8;
    s.options.tol_constraint = 1e-8;
    s.options.qp_tolerance = 1e-10;
    s.options.qp_max_iterations = 100;
}

void expect_inside_hardware_bounds(const Spec& spec, const Eigen::MatrixXd& u) {
    ASSERT_TRUE(u.allFinite());
    for (const MpcInput& in : spec.mpc->inputs)
        for (Eigen::Index i = 0; i < u.rows(); ++i) {
            EXPECT_GE(u(i, in.index), in.lower);
            EXPECT_LE(u(i, in.index), in.upper);
        }
}

// Hard-row margins of all stages along the simulation of dU, stacked (stage-major); absent sides are
// +inf and stay out of every active set.
Eigen::VectorXd hard_margins(const ReferenceSolver& s, const Eigen::MatrixXd& dU, std::vector<std::string>* names = nullptr) {
    Eigen::MatrixXd Z, Y;
    s.simulate(s.z0(), dU, Z, Y);
    const Eigen::VectorXd lo = s.row_lower(), hi = s.row_upper();
    std::vector<double> m;
    for (int i = 0; i < s.N(); ++i) {
        const Eigen::VectorXd h = s.row_values(Z.row(i).transpose(), dU.row(i).transpose(), Y.row(i).transpose());
        for (int k = 0; k < s.ng(); ++k) {
            if (s.rows()[k].soft) continue;
            m.push_back(h(k) - lo(k));
            m.push_back(hi(k) - h(k));
            if (names) { names->push_back(std::to_string(i) + ":" + std::to_string(k) + "L"); names->push_back(std::to_string(i) + ":" + std::to_string(k) + "U"); }
        }
    }
    return Eigen::Map<Eigen::VectorXd>(m.data(), static_cast<Eigen::Index>(m.size()));
}

// The objective in the sequential (Δu-only) form: J + soft penalties along the simulation.
double objective(const ReferenceSolver& s, const Eigen::MatrixXd& dU) {
    Eigen::MatrixXd Z, Y;
    s.simulate(s.z0(), dU, Z, Y);
    return s.cost(dU, Z) + s.soft_penalty(dU, Z);
}

// The NLP's KKT conditions at dU, checked without the solver's multipliers: central differences of the
// objective and of the hard-row margins in the N·NU controls; active set = margins below 1e-7; the
// multipliers are the least-squares fit of ∇f = Σ λ_k ∇c_k over the active set. Returns the fit
// residual ‖∇f − Σλ∇c‖∞ and the multipliers (ordered as the active margins).
struct NlpKkt {
    double stationarity;
    double min_margin;
    Eigen::VectorXd lambda;
    std::vector<int> active;  // indices into hard_margins()
};
NlpKkt nlp_kkt(const ReferenceSolver& s, const Eigen::MatrixXd& dU) {
    const int n = static_cast<int>(dU.size());
    const Eigen::VectorXd c0 = hard_margins(s, dU);
    NlpKkt k;
    k.min_margin = c0.minCoeff();
    for (int j = 0; j < c0.size(); ++j)
        if (c0(j) <= 1e-7) k.active.push_back(j);
    Eigen::VectorXd grad(n);
    Eigen::MatrixXd Jc(static_cast<Eigen::Index>(k.active.size()), n);
    for (int v = 0; v < n; ++v) {
        // step 1e-6: truncation h²·f''' ≈ 1e-12, rounding 1e-16·|f| / h ≈ 1e-8 for |f| ≈ 100
        const double h = 1e-6;
        Eigen::MatrixXd p = dU, m = dU;
        p(v / dU.cols(), v % dU.cols()) += h;
        m(v / dU.cols(), v % dU.cols()) -= h;
        grad(v) = (objective(s, p) - objective(s, m)) / (2 * h);
        const Eigen::VectorXd cp = hard_margins(s, p), cm = hard_margins(s, m);
        for (size_t a = 0; a < k.active.size(); ++a) Jc(static_cast<Eigen::Index>(a), v) = (cp(k.active[a]) - cm(k.active[a])) / (2 * h);
    }
    if (k.active.empty()) {
        k.lambda.resize(0);
        k.stationarity = grad.lpNorm<Eigen::Infinity>();
    } else {
        k.lambda = Jc.transpose().colPivHouseholderQr().solve(grad);
        k.stationarity = (grad - Jc.transpose() * k.lambda).lpNorm<Eigen::Infinity>();
    }
    return k;
}

// The QP multiplier that belongs to hard_margins() entry j (same stacking).
double qp_multiplier(const ReferenceSolver& s, const RefQpSolution& sol, int j) {
    int idx = 0;
    for (int i = 0; i < s.N(); ++i)
        for (int k = 0; k < s.ng(); ++k) {
            if (s.rows()[k].soft) continue;
            if (idx++ == j) return sol.lam_lg[i](k);
            if (idx++ == j) return sol.lam_ug[i](k);
        }
    return NAN;
}

}  // namespace

TEST(ReferenceSolver, NeedsAnMpcPart) {
    Spec spec = hcci_spec();
    spec.mpc.reset();
    EXPECT_THROW(ReferenceSolver{spec}, std::invalid_argument);
}

TEST(ReferenceSolver, LayoutFollowsTheFormulation) {
    const ReferenceSolver s = make_solver();
    // HCCI: one LSTM layer of 4 units (c and h), imep and ca50 fed back, three inputs
    EXPECT_EQ(s.nx(), 8);
    EXPECT_EQ(s.fb(), (std::vector<int>{kImep, kCa50}));
    EXPECT_EQ(s.nz(), 8 + 2 + 3);
    EXPECT_EQ(s.N(), 3);
    // rows: the three inputs, the rate of doi_fuel (the only one with rate bounds), then imep, ca50,
    // nox, mprr; nox has an upper side only, mprr is hard
    ASSERT_EQ(s.ng(), 3 + 1 + 4);
    using K = ReferenceSolver::Row::Kind;
    const auto& r = s.rows();
    for (int j = 0; j < 3; ++j) {
        EXPECT_EQ(r[j].kind, K::Input); EXPECT_EQ(r[j].index, j);
        EXPECT_TRUE(r[j].has_lower && r[j].has_upper && !r[j].soft);
    }
    EXPECT_EQ(r[3].kind, K::Rate); EXPECT_EQ(r[3].index, kFuel);
    for (int o = 0; o < 4; ++o) { EXPECT_EQ(r[4 + o].kind, K::Output); EXPECT_EQ(r[4 + o].index, o); }
    EXPECT_TRUE(r[4 + kNox].soft && !r[4 + kNox].has_lower && r[4 + kNox].has_upper);
    EXPECT_TRUE(!r[4 + kMprr].soft && !r[4 + kMprr].has_lower && r[4 + kMprr].has_upper);
    // normalised bounds: s_u is the input scaling at the network input the input feeds, s_y the output scale
    EXPECT_DOUBLE_EQ(s.row_upper()(0), 1.5 / 0.3);
    EXPECT_DOUBLE_EQ(s.row_lower()(2), 150.0 / 30.0);
    EXPECT_DOUBLE_EQ(s.row_upper()(3), 0.3 / 0.3);
    EXPECT_DOUBLE_EQ(s.row_upper()(4 + kMprr), 15.0 / 2.5);
    // z_0 = [x; y_prev[fb]; u_prev]
    const OperatingPoint op = operating_point(s.model());
    EXPECT_EQ(s.z0().head(8), op.x);
    EXPECT_EQ(s.z0()(8), op.y_prev(kImep));
    EXPECT_EQ(s.z0()(9), op.y_prev(kCa50));
    EXPECT_EQ(s.z0().tail(3), op.u_prev);
}

TEST(ReferenceSolver, QpIsTheGaussNewtonLinearisation) {
    // At an iterate with nonzero Δu and defects (z perturbed off the simulation), every QP block equals
    // its definition evaluated by central differences (step 1e-6, tolerance 1e-6 relative to
    // max(1, |value|): the model is smooth except at ReLU kinks, which a random point misses).
    ReferenceSolver s = make_solver();
    s.set_terminal_weight(2.0);
    const int N = s.N(), nz = s.nz(), nu = s.nu(), n = nz + nu;
    Eigen::MatrixXd dU(N, nu), Z, Y;
    dU << 0.1, -0.05, 5.0, -0.1, 0.02, -3.0, 0.05, 0.0, 2.0;
    s.simulate(s.z0(), dU, Z, Y);
    std::mt19937 g(9);
    for (int i = 1; i <= N; ++i) Z.row(i).head(8) += 0.01 * randn(g, 8).transpose();
    const RefQp qp = s.build_qp(dU, Z);
    const double rho = s.options.regularization, h = 1e-6;
    auto fd = [&](const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& w) {
        const Eigen::VectorXd f0 = f(w);
        Eigen::MatrixXd J(f0.size(), w.size());
        for (int k = 0; k < w.size(); ++k) {
            Eigen::VectorXd p = w, m = w;
            p(k) += h; m(k) -= h;
            J.col(k) = (f(p) - f(m)) / (2 * h);
        }
        return J;
    };
    auto dev = [](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
        return a.size() ? ((a - b).array().abs() / b.array().abs().max(1.0)).maxCoeff() : 0.0;
    };
    const Eigen::VectorXd lo = s.row_lower(), hi = s.row_upper();
    for (int i = 0; i <= N; ++i) {
        SCOPED_TRACE("stage " + std::to_string(i));
        const Eigen::VectorXd z = Z.row(i).transpose();
        const Eigen::VectorXd du = i < N ? Eigen::VectorXd(dU.row(i).transpose()) : Eigen::VectorXd::Zero(nu);
        Eigen::VectorXd w(n);
        w << z, du;
        auto split = [&](const Eigen::VectorXd& v, Eigen::VectorXd& a, Eigen::VectorXd& b) { a = v.head(nz); b = v.tail(nu); };
        auto F = [&](const Eigen::VectorXd& v) { Eigen::VectorXd a, b; split(v, a, b); return s.eval_stage(a, b, false).z_next; };
        auto rows = [&](const Eigen::VectorXd& v) { Eigen::VectorXd a, b; split(v, a, b); return s.row_values(a, b, s.eval_stage(a, b, false).y); };
        auto res = [&](const Eigen::VectorXd& v) { Eigen::VectorXd a, b; split(v, a, b); return s.residual(i, a, b, s.eval_stage(a, b, false), nullptr); };
        const Eigen::MatrixXd Jr = fd(res, w);
        const Eigen::VectorXd r = res(w);
        const Eigen::MatrixXd H = 2 * Jr.transpose() * Jr + rho * Eigen::MatrixXd::Identity(n, n);
        const Eigen::VectorXd gr = 2 * Jr.transpose() * r;
        if (i == N) {
            // terminal: y_N = g(z_N, 0), weight terminal_weight · w_o, Hessian and gradient on dz_N only
            EXPECT_LE(dev(qp.Q_N, H.topLeftCorner(nz, nz)), 1e-6);
            EXPECT_LE(dev(qp.q_N, gr.head(nz)), 1e-6);
            EXPECT_EQ(r.size(), 3);  // imep, ca50, nox carry weights
            break;
        }
        const Eigen::MatrixXd JF = fd(F, w), Jh = fd(rows, w);
        EXPECT_LE(dev(qp.A[i], JF.leftCols(nz)), 1e-6);
        EXPECT_LE(dev(qp.B[i], JF.rightCols(nu)), 1e-6);
        EXPECT_LE(dev(qp.b[i], F(w) - Z.row(i + 1).transpose()), 1e-12);  // the defect
        EXPECT_GT(qp.b[i].norm(), 1e-3);
        EXPECT_LE(dev(qp.C[i], Jh.leftCols(nz)), 1e-6);
        EXPECT_LE(dev(qp.D[i], Jh.rightCols(nu)), 1e-6);
        EXPECT_LE(dev(qp.Q[i], H.topLeftCorner(nz, nz)), 1e-6);
        EXPECT_LE(dev(qp.S[i], H.bottomLeftCorner(nu, nz)), 1e-6);
        EXPECT_LE(dev(qp.R[i], H.bottomRightCorner(nu, nu)), 1e-6);
        EXPECT_LE(dev(qp.q[i], gr.head(nz)), 1e-6);
        EXPECT_LE(dev(qp.r[i], gr.tail(nu)), 1e-6);
        // g = ∇J_i: the gradient of the stage's least-squares term itself (no ½ in J)
        auto Ji = [&](const Eigen::VectorXd& v) { return Eigen::VectorXd::Constant(1, res(v).squaredNorm()); };
        EXPECT_LE(dev(fd(Ji, w).transpose(), gr), 1e-6);
        EXPECT_EQ(r.size(), 3 + 2 + 3);  // 3 weighted outputs, 2 weighted inputs, 3 rate weights
        // bounds minus current values
        const Eigen::VectorXd hv = rows(w);
        for (int k = 0; k < s.ng(); ++k) {
            if (qp.has_lower[i][k]) EXPECT_NEAR(qp.lg[i](k), lo(k) - hv(k), 1e-12);
            if (qp.has_upper[i][k]) EXPECT_NEAR(qp.ug[i](k), hi(k) - hv(k), 1e-12);
            EXPECT_EQ(qp.soft[i][k], s.rows()[k].soft);
        }
        EXPECT_EQ(qp.zl[i](4 + kImep), 10.0);
        EXPECT_EQ(qp.Zu[i](4 + kNox), 100.0);
    }
    EXPECT_EQ(qp.dz0, Eigen::VectorXd::Zero(nz));
}

TEST(ReferenceSolver, SqpConvergesToAKktPointOfTheNlp) {
    // Base problem (no constraint active) and one with a hard output bound active (mprr ≤ 4.36895, just
    // below its unconstrained value): SUCCESS at tolerance 1e-8, and an independent KKT check by finite
    // differences: stationarity of the reduced objective with least-squares multipliers ≤ 1e-5 (the
    // central-difference error is about 1e-8 per component; 1e-5 leaves room for the 9 x |active| fit),
    // multipliers ≥ 0 and equal to the QP's to 1e-3 relative, hard rows feasible to 1e-8.
    for (double mprr_upper : {15.0, 4.36895}) {
        SCOPED_TRACE("mprr upper " + std::to_string(mprr_upper));
        ReferenceSolver s = make_solver();
        converge_options(s);
        s.set_output_bounds(kMprr, 0.0, mprr_upper);
        const RefResult r = s.solve();
        ASSERT_EQ(r.status, RefStatus::Success) << to_string(r.status);
        EXPECT_LE(r.stationarity, 1e-8);
        EXPECT_LE(r.constraint_residual, 1e-8);
        EXPECT_EQ(r.max_defect, 0.0);
        expect_inside_hardware_bounds(hcci_spec(), r.u);
        const NlpKkt k = nlp_kkt(s, r.du);
        EXPECT_LE(k.stationarity, 1e-5);
        EXPECT_GE(k.min_margin, -1e-8);
        const RefQpSolution& last = r.iterations.back().qp_solution;
        for (size_t a = 0; a < k.active.size(); ++a) {
            EXPECT_GE(k.lambda(static_cast<Eigen::Index>(a)), -1e-6);
            const double lq = qp_multiplier(s, last, k.active[a]);
            EXPECT_NEAR(k.lambda(static_cast<Eigen::Index>(a)), lq, 1e-3 * std::max(1.0, std::abs(lq)));
        }
        if (mprr_upper < 15) {
            ASSERT_FALSE(k.active.empty());  // the bound is reached...
            EXPECT_GT(k.lambda.maxCoeff(), 0.1);  // ...and holds the solution back
            EXPECT_LE(r.y.col(kMprr).maxCoeff(), mprr_upper + 1e-8 * 2.5);
        } else {
            EXPECT_TRUE(k.active.empty());
        }
    }
}

TEST(ReferenceSolver, SqpConvergesWithInputAndRateBoundsActive) {
    // An input reference far above the hardware bound (doi_fuel → 3 with weight 1) drives doi_fuel to
    // its rate bound (+0.25 per cycle from 0.9) and then to its upper bound 1.5. (With the spec's ±0.3,
    // 0.9 + 2·0.3 = 1.5 would make three active rows dependent: no unique multipliers to compare.)
    ReferenceSolver s = make_solver();
    converge_options(s);
    s.set_input_weight(kFuel, 1.0);
    s.set_input_reference(kFuel, 3.0);
    s.set_rate_bounds(kFuel, -0.25, 0.25);
    const RefResult r = s.solve();
    ASSERT_EQ(r.status, RefStatus::Success) << to_string(r.status);
    expect_inside_hardware_bounds(hcci_spec(), r.u);
    EXPECT_NEAR(r.u(0, kFuel), 1.15, 1e-8);
    EXPECT_NEAR(r.u(1, kFuel), 1.4, 1e-8);
    EXPECT_NEAR(r.u(2, kFuel), 1.5, 1e-8);
    const NlpKkt k = nlp_kkt(s, r.du);
    EXPECT_EQ(k.active.size(), 3u);  // rate at stages 0 and 1, input upper at stage 2
    EXPECT_LE(k.stationarity, 1e-5);
    EXPECT_GE(k.lambda.minCoeff(), 0.1);
    const RefQpSolution& last = r.iterations.back().qp_solution;
    for (size_t a = 0; a < k.active.size(); ++a) {
        const double lq = qp_multiplier(s, last, k.active[a]);
        EXPECT_NEAR(k.lambda(static_cast<Eigen::Index>(a)), lq, 1e-3 * std::max(1.0, std::abs(lq)));
    }
}

TEST(ReferenceSolver, FixedStepConvergesToTheSameSolution) {
    // Full-step multiple shooting reaches the same KKT point (the solutions are unique here): plans agree
    // to 1e-7 (both stop at ‖H d‖ ≤ 1e-8; the reduced Hessian's smallest eigenvalue is O(0.1)).
    for (double mprr_upper : {15.0, 4.36895}) {
        SCOPED_TRACE("mprr upper " + std::to_string(mprr_upper));
        ReferenceSolver a = make_solver(), b = make_solver();
        converge_options(a);
        converge_options(b);
        a.set_output_bounds(kMprr, 0.0, mprr_upper);
        b.set_output_bounds(kMprr, 0.0, mprr_upper);
        b.options.globalization = SolverOptions::Globalization::FixedStep;
        const RefResult ra = a.solve(), rb = b.solve();
        ASSERT_EQ(ra.status, RefStatus::Success);
        ASSERT_EQ(rb.status, RefStatus::Success);
        EXPECT_LE((ra.u - rb.u).cwiseAbs().maxCoeff(), 1e-7);
        EXPECT_LE(rb.max_defect, 1e-8);
    }
}

TEST(ReferenceSolver, MeritLineSearchFollowsTheFormulation) {
    // Every iteration: the QP was built at the simulated trajectory (zero defects, dz_0 = 0); the step
    // is α·du with α a power of ½ meeting φ(α) ≤ φ(0) − 1e-4·α·pred (pred: the merit's predicted
    // reduction, predicted_merit_decrease); μ_h ≥ 10, above 1.1 x the
    // hard multipliers, never decreasing; the next iterate is the simulation of the new controls.
    ReferenceSolver s = make_solver();
    converge_options(s);
    s.set_input_weight(kFuel, 1.0);
    s.set_input_reference(kFuel, 3.0);
    s.set_output_bounds(kImep, 1.0, 2.98);
    s.set_output_bounds(kMprr, 0.0, 4.3702);
    const RefResult r = s.solve();
    ASSERT_GE(r.iterations.size(), 2u);
    double mu_prev = 0;
    bool some_backtracking = false;
    for (size_t k = 0; k + 1 < r.iterations.size(); ++k) {
        SCOPED_TRACE("iteration " + std::to_string(k));
        const RefIteration& it = r.iterations[k];
        Eigen::MatrixXd Zs, Ys;
        s.simulate(s.z0(), it.dU, Zs, Ys);
        EXPECT_LE((it.Z - Zs).cwiseAbs().maxCoeff(), 0.0);
        for (int i = 0; i < s.N(); ++i) EXPECT_LE(it.qp.b[i].lpNorm<Eigen::Infinity>(), 1e-12);
        EXPECT_EQ(it.qp.dz0, Eigen::VectorXd::Zero(s.nz()));
        EXPECT_GE(it.mu_h, 10.0);
        EXPECT_GE(it.mu_h, mu_prev);
        mu_prev = it.mu_h;
        for (int i = 0; i < s.N(); ++i) EXPECT_GE(it.mu_h, 1.1 * it.qp_solution.lam_ug[i](4 + kMprr) - 1e-12);
        EXPECT_NEAR(it.merit_0, s.merit(it.dU, it.mu_h), 1e-12 * std::abs(it.merit_0));
        EXPECT_NEAR(it.model_decrease, qp_model_decrease(it.qp, it.qp_solution), 1e-12);
        EXPECT_NEAR(it.predicted_decrease, s.predicted_merit_decrease(it.qp, it.qp_solution, it.mu_h), 1e-12);
        if (it.alpha == 0) continue;  // converged or MINSTEP: covered by the status
        EXPECT_EQ(std::exp2(std::round(std::log2(it.alpha))), it.alpha);
        EXPECT_EQ(it.line_search_trials, 1 - static_cast<int>(std::round(std::log2(it.alpha))));
        some_backtracking |= it.alpha < 1;
        EXPECT_GT(it.predicted_decrease, s.merit_resolution(it.merit_0));
        EXPECT_LE(it.merit_accepted, it.merit_0 - 1e-4 * it.alpha * it.predicted_decrease);
        Eigen::MatrixXd step(s.N(), s.nu());
        for (int i = 0; i < s.N(); ++i) step.row(i) = it.qp_solution.du[i].transpose();
        EXPECT_LE((it.dU_after - (it.dU + it.alpha * step)).cwiseAbs().maxCoeff(), 1e-15);
        EXPECT_EQ(r.iterations[k + 1].dU, it.dU_after);
    }
    EXPECT_TRUE(some_backtracking);
}

TEST(ReferenceSolver, FixedStepTakesFullStepsAndCarriesTheDefects) {
    ReferenceSolver s = make_solver();
    converge_options(s);
    s.options.globalization = SolverOptions::Globalization::FixedStep;
    s.options.max_sqp_iterations = 3;
    s.options.tol_stationarity = s.options.tol_constraint = 1e-14;  // three full iterations
    const RefResult r = s.solve();
    ASSERT_EQ(r.status, RefStatus::MaxIter);
    ASSERT_EQ(r.iterations.size(), 3u);
    for (size_t k = 0; k < 3; ++k) {
        const RefIteration& it = r.iterations[k];
        EXPECT_EQ(it.alpha, 1.0);
        for (int i = 0; i < s.N(); ++i) {
            EXPECT_LE((it.dU_after.row(i) - it.dU.row(i) - it.qp_solution.du[i].transpose()).cwiseAbs().maxCoeff(), 1e-15);
            EXPECT_LE((it.Z_after.row(i + 1) - it.Z.row(i + 1) - it.qp_solution.dz[i + 1].transpose()).cwiseAbs().maxCoeff(), 1e-12);
            // the QP's defects are those of its iterate
            const Eigen::VectorXd zn = s.eval_stage(it.Z.row(i).transpose(), it.dU.row(i).transpose(), false).z_next;
            EXPECT_LE((it.qp.b[i] - (zn - it.Z.row(i + 1).transpose())).cwiseAbs().maxCoeff(), 1e-15);
        }
        EXPECT_EQ(it.Z_after.row(0), s.z0().transpose());
        EXPECT_NEAR(it.constraint_residual, s.max_hard_violation(it.dU, it.Z) + s.max_defect(it.dU, it.Z), 1e-15);
        if (k > 0) {
            EXPECT_EQ(it.dU, r.iterations[k - 1].dU_after);
        }
    }
    EXPECT_GT(r.iterations[1].qp.b[0].norm(), 0.0);  // after a full step the trajectory has defects
    // reported defect: the final iterate's, before the returned trajectory is re-simulated
    EXPECT_NEAR(r.max_defect, s.max_defect(r.iterations[2].dU_after, r.iterations[2].Z_after), 1e-15);
    Eigen::MatrixXd Zs, Ys;
    s.simulate(s.z0(), r.du, Zs, Ys);
    EXPECT_EQ(r.z, Zs);
    EXPECT_EQ(r.y, Ys);
}

TEST(ReferenceSolver, SpecOptionsGiveThreeIterationsAndAValidPlan) {
    // The spec's solver section: 3 iterations, tolerances 1e-6. This problem needs 4 QPs to reach
    // 1e-6, so the solve ends with MAXITER after exactly 3 (a valid plan, the normal case).
    ReferenceSolver s = make_solver();
    EXPECT_EQ(s.options.max_sqp_iterations, 3);
    const RefResult r = s.solve();
    EXPECT_EQ(r.status, RefStatus::MaxIter);
    EXPECT_EQ(r.sqp_iterations, 3);
    int qp_its = 0;
    for (const RefIteration& it : r.iterations) {
        EXPECT_EQ(it.qp_solution.status, REF_QP_SUCCESS);
        EXPECT_LE(qp_kkt_residuals(it.qp, it.qp_solution).max(), 1e-6);  // QP tolerance 1e-8 in the spec
        qp_its += it.qp_solution.iterations;
    }
    EXPECT_EQ(r.qp_iterations, qp_its);
    expect_inside_hardware_bounds(hcci_spec(), r.u);
    // the returned trajectory is the simulation of the returned controls
    EXPECT_LE((r.u - s.du_to_plan(r.du, s.z0().tail(3))).cwiseAbs().maxCoeff(), 1e-12);
    Eigen::MatrixXd Zs, Ys;
    s.simulate(s.z0(), r.du, Zs, Ys);
    EXPECT_EQ(r.z, Zs);
    EXPECT_EQ(r.y, Ys);
    // and its cost went down from the held input
    EXPECT_LT(r.cost, r.iterations[0].merit_0);
}

TEST(ReferenceSolver, FirstSolveHoldsThePreviousInput) {
    ReferenceSolver s = make_solver();
    s.options.max_sqp_iterations = 1;
    const RefResult r = s.solve();
    const Eigen::VectorXd u_prev = s.z0().tail(3);
    for (int i = 0; i < s.N(); ++i) EXPECT_EQ(r.u_start.row(i), u_prev.transpose());
    EXPECT_EQ(r.iterations[0].dU, Eigen::MatrixXd::Zero(s.N(), s.nu()));
}

TEST(ReferenceSolver, LaterSolvesStartFromTheShiftedClampedPlan) {
    ReferenceSolver s = make_solver();
    converge_options(s);
    s.set_input_weight(kFuel, 1.0);
    s.set_input_reference(kFuel, 3.0);  // a plan that moves: 1.2, 1.5, 1.5
    const RefResult r1 = s.solve();
    ASSERT_EQ(r1.status, RefStatus::Success);
    // next cycle: the plant did what the model predicted, u_0 was applied
    s.set_initial_z(r1.z.row(1).transpose());
    s.options.max_sqp_iterations = 1;
    const RefResult r2 = s.solve();
    Eigen::MatrixXd shifted(3, 3);
    shifted << r1.u.row(1), r1.u.row(2), r1.u.row(2);
    // inside all bounds already: clamping changes nothing (up to the rounding of 1.5 − 1.2 vs 0.3)
    EXPECT_LE((r2.u_start - shifted).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(r2.iterations[0].dU, s.plan_to_du(r2.u_start, r1.u.row(0).transpose()));
    Eigen::MatrixXd Zs, Ys;
    s.simulate(s.z0(), r2.iterations[0].dU, Zs, Ys);
    EXPECT_EQ(r2.iterations[0].Z, Zs);  // re-simulated from the new z_0

    // Bounds changed at run time: the shifted plan is clamped to the new hardware bound and to the
    // rate bound relative to the previous input (doi_fuel ±0.3; the hardware bound wins over the rate).
    s.set_input_bounds(kFuel, 0.0, 1.0);
    s.set_input_bounds(kNvo, 150.0, r2.u(1, kNvo) - 1.0);
    s.set_initial_z(r2.z.row(1).transpose());
    const RefResult r3 = s.solve();
    const Eigen::MatrixXd expect = s.clamp_plan(s.shift_plan(r2.u), r2.u.row(0).transpose());
    EXPECT_EQ(r3.u_start, expect);
    EXPECT_DOUBLE_EQ(r3.u_start(0, kFuel), 1.0);  // 1.5 → hardware 1.0, although the rate allows ≥ 1.2
    EXPECT_DOUBLE_EQ(r3.u_start(0, kNvo), r2.u(1, kNvo) - 1.0);
}

TEST(ReferenceSolver, InfeasibleStartFallsBackToClampedControls) {
    // u_prev = 3.0 ms of fuel, twice the hardware maximum, with a rate bound of 0.3 per cycle: no
    // control can satisfy both. The formulation allows INFEASIBLE or QP_FAILURE; the reference's phase-1
    // check finds the contradiction, so INFEASIBLE. The plan is the held input clamped, stage by stage,
    // to the hardware bound (which wins over the rate bound).
    ReferenceSolver s(hcci_spec());
    const OperatingPoint op = operating_point(s.model());
    Eigen::VectorXd u_prev = op.u_prev;
    u_prev(kFuel) = 3.0;
    s.set_initial_state(op.x, op.y_prev, u_prev);
    const RefResult r = s.solve();
    EXPECT_EQ(r.status, RefStatus::Infeasible) << to_string(r.status);
    expect_inside_hardware_bounds(hcci_spec(), r.u);
    for (int i = 0; i < s.N(); ++i) {
        EXPECT_EQ(r.u(i, kFuel), 1.5);
        EXPECT_EQ(r.u(i, kWater), op.u_prev(kWater));
        EXPECT_EQ(r.u(i, kNvo), op.u_prev(kNvo));
    }
    EXPECT_TRUE(r.z.allFinite() && r.y.allFinite());
    // the fallback is the new plan: the next solve starts from it, shifted
    EXPECT_EQ(s.plan(), r.u);
}

TEST(ReferenceSolver, NonFiniteMeasurementFallsBack) {
    ReferenceSolver s(hcci_spec());
    const OperatingPoint op = operating_point(s.model());
    Eigen::VectorXd x = op.x;
    x(2) = NAN;
    s.set_initial_state(x, op.y_prev, op.u_prev);
    const RefResult r = s.solve();
    EXPECT_EQ(r.status, RefStatus::NanDetected);
    expect_inside_hardware_bounds(hcci_spec(), r.u);
    // a non-finite previous input: the plan is still finite (the bound midpoint) and inside the bounds
    Eigen::VectorXd u = op.u_prev;
    u(kWater) = INFINITY;
    ReferenceSolver t(hcci_spec());
    t.set_initial_state(op.x, op.y_prev, u);
    const RefResult q = t.solve();
    EXPECT_EQ(q.status, RefStatus::NanDetected);
    expect_inside_hardware_bounds(hcci_spec(), q.u);
}

namespace {

// Cycle 1 of the RTI tests: converged by SQP with the fuel held near 1.3 (weight 0.2); returns the
// state its plan predicts for cycle 2.
Eigen::VectorXd converge_first_cycle(ReferenceSolver& s) {
    converge_options(s);
    s.set_input_weight(kFuel, 0.2);
    s.set_input_reference(kFuel, 1.3);
    const RefResult r1 = s.solve();
    EXPECT_EQ(r1.status, RefStatus::Success);
    return r1.z.row(1).transpose();
}

}  // namespace

TEST(ReferenceSolver, RtiFeedbackIsOneFullStepOnThePreparedQp) {
    // Cycle 1 by SQP; cycle 2 by RTI with fixed_step: prepare() shifts and linearises at the predicted
    // state (READY), feedback() embeds the measured z_0 as dz_0 and takes one full step.
    ReferenceSolver s = make_solver();
    const Eigen::VectorXd z_pred = converge_first_cycle(s);

    ReferenceSolver sqp1 = s;  // for comparison: one fixed-step SQP iteration from the same warm start
    s.options.mode = SolverOptions::Mode::Rti;
    s.options.globalization = SolverOptions::Globalization::FixedStep;  // no acceptance test (tested below)
    s.options.rti_input_step_limit = 0;  // SQP has no such limit (the next test covers it)
    s.options.rti_preparation_iterations = 0;  // classic RTI (the advanced step: below)
    EXPECT_EQ(s.prepare(), RefStatus::Ready);
    const ReferenceSolver prepared = s;

    // measured = predicted: dz_0 = 0, and the step equals one full-step SQP iteration
    s.set_initial_z(z_pred);
    const RefResult f0 = s.feedback();
    ASSERT_EQ(f0.status, RefStatus::Success);
    ASSERT_EQ(f0.iterations.size(), 1u);
    EXPECT_EQ(f0.iterations[0].qp.dz0, Eigen::VectorXd::Zero(s.nz()));
    sqp1.set_initial_z(z_pred);
    sqp1.options.globalization = SolverOptions::Globalization::FixedStep;
    sqp1.options.max_sqp_iterations = 1;
    sqp1.options.tol_stationarity = sqp1.options.tol_constraint = 1e-14;
    const RefResult q1 = sqp1.solve();
    EXPECT_LE((f0.u - q1.u).cwiseAbs().maxCoeff(), 1e-12);

    // a measurement off the prediction enters only as dz_0 (same QP otherwise); without an active-set
    // change the feedback is linear in dz_0: the responses to ±δ are opposite to the QP tolerance
    std::mt19937 g(2);
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(s.nz());
    delta.head(8) = 1e-3 * randn(g, 8);
    Eigen::MatrixXd resp[2];
    for (int sign = 0; sign < 2; ++sign) {
        ReferenceSolver t = prepared;
        t.set_initial_z(z_pred + (sign ? -1.0 : 1.0) * delta);
        const RefResult f = t.feedback();
        ASSERT_EQ(f.status, RefStatus::Success);
        EXPECT_LE((f.iterations[0].qp.dz0 - (sign ? -1.0 : 1.0) * delta).cwiseAbs().maxCoeff(), 1e-15);
        for (int i = 0; i < s.N(); ++i) {
            EXPECT_EQ(f.iterations[0].qp.Q[i], f0.iterations[0].qp.Q[i]);
            EXPECT_EQ(f.iterations[0].qp.lg[i], f0.iterations[0].qp.lg[i]);
        }
        expect_inside_hardware_bounds(hcci_spec(), f.u);
        resp[sign] = f.u - f0.u;
    }
    EXPECT_GT(resp[0].cwiseAbs().maxCoeff(), 1e-6);
    EXPECT_LE((resp[0] + resp[1]).cwiseAbs().maxCoeff(), 1e-7);

    // solve() in RTI mode is prepare + feedback
    const RefResult f2 = s.solve();
    EXPECT_EQ(f2.status, RefStatus::Success);
    EXPECT_EQ(f2.sqp_iterations, 1);
}

TEST(ReferenceSolver, RtiFeedbackMovesNoInputFurtherThanItsStepLimit) {
    // Cycle 1 converged at a fuel reference of 1.3; then the fuel reference jumps to 0.1 with a heavy
    // weight. Without a limit RTI's full step (fixed_step) moves the fuel by more than 0.25 of its range;
    // with a limit of 0.2 every planned input stays within 0.2 of its range of the prepared plan (to
    // 1e-9: the QP tolerance of 1e-10 in normalised units), and the fuel of the first stage reaches it.
    ReferenceSolver s = make_solver();
    const Eigen::VectorXd z_pred = converge_first_cycle(s);
    s.set_input_weight(kFuel, 500.0);
    s.set_input_reference(kFuel, 0.1);
    s.options.mode = SolverOptions::Mode::Rti;
    s.options.globalization = SolverOptions::Globalization::FixedStep;
    s.options.rti_preparation_iterations = 0;
    EXPECT_EQ(s.options.rti_input_step_limit, 0.25);  // the spec's default
    Eigen::MatrixXd range(1, s.nu());
    for (const MpcInput& in : hcci_spec().mpc->inputs) range(0, in.index) = in.upper - in.lower;
    auto feedback_moves = [&](double limit) {
        ReferenceSolver t = s;
        t.options.rti_input_step_limit = limit;
        EXPECT_EQ(t.prepare(), RefStatus::Ready);
        t.set_initial_z(z_pred);
        const RefResult f = t.feedback();
        EXPECT_EQ(f.status, RefStatus::Success);
        Eigen::MatrixXd move = (f.u - f.u_start).cwiseAbs();
        for (Eigen::Index i = 0; i < move.rows(); ++i) move.row(i) = move.row(i).cwiseQuotient(range);
        return move;  // N x NU, fractions of each input's range
    };
    const Eigen::MatrixXd free_move = feedback_moves(0.0), limited_move = feedback_moves(0.2);
    EXPECT_GT(free_move(0, kFuel), 0.25);
    EXPECT_LE(limited_move.maxCoeff(), 0.2 + 1e-9);
    EXPECT_NEAR(limited_move(0, kFuel), 0.2, 1e-9);
}

TEST(ReferenceSolver, RtiAcceptanceTestKeepsTheFirstStepThatDoesNotRaiseTheMerit) {
    // merit_backtracking: the feedback simulates du + alpha d from the measured z_0 and keeps the first
    // alpha = 1, 1/2, ... (max_line_search_steps trials) whose merit is at most the prepared plan's
    // (alpha = 0), else the prepared plan; the full step also when its merit is at most the QP model's
    // merit of the prepared plan, which is the exact one when the measurement is the prediction.
    // Checked against merit() itself after reference jumps from
    // the converged first cycle, measured on and off the prediction, with and without the limit: the
    // fuel jump takes the full step, the IMEP and CA50 jumps 1/8 to 1/2 of it.
    ReferenceSolver s0 = make_solver();
    const Eigen::VectorXd z_pred = converge_first_cycle(s0);
    s0.options.mode = SolverOptions::Mode::Rti;
    s0.options.rti_preparation_iterations = 0;
    ASSERT_EQ(s0.options.globalization, SolverOptions::Globalization::MeritBacktracking);
    std::mt19937 g(3);
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(s0.nz());
    delta.head(8) = 0.3 * randn(g, 8);
    std::set<double> alphas;
    for (int scenario = 0; scenario < 3; ++scenario)
        for (double limit : {0.0, 0.25})
            for (double off : {0.0, 1.0, -1.0}) {
                ReferenceSolver t = s0;
                t.options.rti_input_step_limit = limit;
                Eigen::VectorXd r = t.references().row(0).transpose();
                if (scenario == 0) { t.set_input_weight(kFuel, 500.0); t.set_input_reference(kFuel, 0.1); }
                if (scenario == 1) { r(0) *= 0.3; t.set_output_weight(0, 100.0); }
                if (scenario == 2) { r(1) += 10; t.set_output_weight(1, 100.0); }
                t.set_reference_all(r);
                ASSERT_EQ(t.prepare(), RefStatus::Ready);
                t.set_initial_z(z_pred + off * delta);
                const RefResult f = t.feedback();
                ASSERT_EQ(f.status, RefStatus::Success);
                const RefIteration& it = f.iterations.at(0);
                EXPECT_EQ(it.merit_0, t.merit(it.dU, it.mu_h));
                if (off == 0) EXPECT_NEAR(it.merit_model_0, it.merit_0, 1e-12 * it.merit_0);
                Eigen::MatrixXd step(t.N(), t.nu());
                for (int i = 0; i < t.N(); ++i) step.row(i) = it.qp_solution.du[i].transpose();
                double expected = 0, alpha = 1;
                for (int k = 0; k < t.options.max_line_search_steps && expected == 0; ++k, alpha /= 2) {
                    const double phi = t.merit(it.dU + alpha * step, it.mu_h);
                    if (phi <= it.merit_0 || (k == 0 && phi <= it.merit_model_0)) expected = alpha;
                }
                EXPECT_EQ(it.alpha, expected) << "limit " << limit << " off " << off;
                EXPECT_EQ(it.dU_after, it.dU + expected * step);
                EXPECT_LE(it.merit_accepted, std::max(it.merit_0, it.merit_model_0));
                EXPECT_LE((f.du - it.dU_after).cwiseAbs().maxCoeff(), 1e-9);  // finish() clamps to the QP tolerance
                alphas.insert(it.alpha);
            }
    EXPECT_EQ(alphas.count(1.0), 1u) << "some case takes the full step";
    EXPECT_LT(*alphas.begin(), 1.0) << "some case takes a shortened step";
    EXPECT_GT(*alphas.begin(), 0.0);
}

TEST(ReferenceSolver, RtiAdvancedStepOnThePredictionIsTheSqpsNextIteration) {
    // rti_preparation_iterations = k: prepare() runs k SQP iterations from the predicted state and
    // linearises at their plan. So the prepared plan is the k-iteration SQP's plan from that state, and
    // a feedback whose measurement is the prediction (dz_0 = 0) solves the QP of the SQP's iteration
    // k + 1 and takes its full step (no trust region here: limit 0). After a fuel reference jump both
    // SQP iterations move the plan (the second by 1e-4 or more); the SQP stops converged at its third,
    // whose step (7e-4 CAD of NVO) the feedback takes, so the feedback is compared for k = 1. The same
    // operations in the same order: the plans agree to the last bit (tolerance 1e-12).
    ReferenceSolver s = make_solver();
    const Eigen::VectorXd z_pred = converge_first_cycle(s);
    s.set_input_weight(kFuel, 500.0);
    s.set_input_reference(kFuel, 0.6);
    auto sqp_plan = [&](int iterations) {
        ReferenceSolver q = s;
        q.options.max_sqp_iterations = iterations;
        q.options.tol_stationarity = q.options.tol_constraint = 1e-14;
        q.set_initial_z(z_pred);
        const RefResult r = q.solve();
        EXPECT_EQ(r.iterations.size(), static_cast<size_t>(iterations));
        for (const RefIteration& it : r.iterations) EXPECT_EQ(it.alpha, 1.0);
        return r;
    };
    const RefResult q1 = sqp_plan(1), q2 = sqp_plan(2);
    EXPECT_GT((q2.iterations[1].dU - q2.iterations[0].dU).cwiseAbs().maxCoeff(), 1e-4);
    for (int k : {1, 2}) {
        ReferenceSolver rti = s;
        rti.options.mode = SolverOptions::Mode::Rti;
        rti.options.rti_input_step_limit = 0;
        rti.options.rti_preparation_iterations = k;
        ASSERT_EQ(rti.prepare(), RefStatus::Ready);
        rti.set_initial_z(z_pred);
        const RefResult f = rti.feedback();
        ASSERT_EQ(f.status, RefStatus::Success);
        EXPECT_EQ(f.iterations.at(0).qp.dz0, Eigen::VectorXd::Zero(s.nz()));
        EXPECT_LE((f.u_start - (k == 1 ? q1 : q2).u).cwiseAbs().maxCoeff(), 1e-12) << "k " << k;
        if (k == 1) {
            EXPECT_EQ(f.iterations.at(0).alpha, 1.0);
            EXPECT_LE((f.u - q2.u).cwiseAbs().maxCoeff(), 1e-12);
        }
    }
}

TEST(ReferenceSolver, SettersValidateTheirArguments) {
    ReferenceSolver s = make_solver();
    EXPECT_THROW(s.set_rate_bounds(kWater, -1, 1), std::invalid_argument);   // doi_water has no rate row
    EXPECT_THROW(s.set_output_weight(7, 1.0), std::invalid_argument);
    EXPECT_THROW(s.set_input_weight(0, -1.0), std::invalid_argument);
    EXPECT_THROW(s.set_reference(4, Eigen::VectorXd::Zero(4)), std::invalid_argument);
    EXPECT_THROW(s.set_initial_state(Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(4), Eigen::VectorXd::Zero(3)), std::invalid_argument);
    // nox has an upper side only: a lower value is ignored, not invented
    s.set_output_bounds(kNox, 50.0, 250.0);
    EXPECT_EQ(s.row_lower()(4 + kNox), -std::numeric_limits<double>::infinity());
    EXPECT_DOUBLE_EQ(s.row_upper()(4 + kNox), 250.0 / 80.0);
    // references: one value for all stages from the spec, per stage at run time
    EXPECT_EQ(s.references()(2, kImep), 3.0);
    s.set_reference(1, Eigen::Vector4d(3.5, 6, 0, 0));
    EXPECT_EQ(s.references()(1, kImep), 3.5);
    EXPECT_EQ(s.references()(0, kImep), 3.0);
}
