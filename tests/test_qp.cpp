// The generated QP solvers on random OCP QPs with N from 1 to 30, all three methods (Riccati recursion,
// qp.c; full condensing with a dense IPM, qp_condensed.c; full condensing with a dual active set,
// qp_active_set.c): KKT conditions checked directly, the
// unconstrained case against a dense solve, degenerate (weakly active) bounds, an infeasible problem, and
// the two methods against each other on the same problems; QPs recorded from the HCCI loop (tests/data).
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "qp_problem.hpp"

namespace {

// Dense solve of the equality-constrained QP (no rows): unknowns [dz_1..dz_N, du_0..du_{N-1}, pi].
QpResult dense_unconstrained(const QpProblem& p) {
    const int nzv = p.N * p.nz, nuv = p.N * p.nu, n = nzv + nuv, m = p.N * p.nz;
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + m, n + m);
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n + m);
    auto zi = [&](int i) { return (i - 1) * p.nz; };         // dz_i, i >= 1
    auto ui = [&](int i) { return nzv + i * p.nu; };         // du_i
    for (int i = 0; i <= p.N; ++i) {
        if (i > 0) {
            K.block(zi(i), zi(i), p.nz, p.nz) += p.Q[i];
            rhs.segment(zi(i), p.nz) -= p.q[i];
        }
        if (i == p.N) break;
        K.block(ui(i), ui(i), p.nu, p.nu) += p.R[i];
        rhs.segment(ui(i), p.nu) -= p.r[i];
        if (i > 0) {
            K.block(ui(i), zi(i), p.nu, p.nz) += p.S[i];
            K.block(zi(i), ui(i), p.nz, p.nu) += p.S[i].transpose();
        } else {
            rhs.segment(ui(0), p.nu) -= p.S[0] * p.dz0;  // dz_0 is fixed
        }
        // dynamics row block i: A dz_i + B du_i - dz_{i+1} = -b
        const int row = n + i * p.nz;
        if (i > 0) K.block(row, zi(i), p.nz, p.nz) = p.A[i];
        K.block(row, ui(i), p.nz, p.nu) = p.B[i];
        K.block(row, zi(i + 1), p.nz, p.nz) = -Eigen::MatrixXd::Identity(p.nz, p.nz);
        rhs.segment(row, p.nz) = -p.b[i] - (i == 0 ? Eigen::VectorXd(p.A[0] * p.dz0) : Eigen::VectorXd::Zero(p.nz));
    }
    K.topRightCorner(n, m) = K.bottomLeftCorner(m, n).transpose();
    const Eigen::VectorXd x = K.fullPivLu().solve(rhs);
    QpResult s;
    s.dz.push_back(p.dz0);
    for (int i = 1; i <= p.N; ++i) s.dz.push_back(x.segment(zi(i), p.nz));
    for (int i = 0; i < p.N; ++i) s.du.push_back(x.segment(ui(i), p.nu));
    return s;
}

void remove_rows(QpProblem& p) {
    for (int i = 0; i < p.N; ++i)
        for (int j = 0; j < p.ng; ++j) p.has_lg[i][j] = p.has_ug[i][j] = p.soft[i][j] = 0;
}

}  // namespace

TEST(GeneratedQp, HorizonsFrom1To30AreCompiledIn) {
    std::vector<int> horizons;
    for (const auto& q : generated_qps()) horizons.push_back(q.N);
    for (int n : {1, 2, 3, 5, 10, 20, 30}) EXPECT_NE(std::find(horizons.begin(), horizons.end(), n), horizons.end()) << n;
}

TEST(GeneratedQp, RandomQpsSatisfyTheKktConditions) {
    // Interior point: tol 1e-10 on the IPM's scaled residuals and mu; the directly recomputed residuals
    // are of the same order times the problem's norms (|H| ~ 1-10): 1e-7 leaves a wide margin without
    // hiding errors. Active set: no barrier, the solution is exact up to rounding (measured 1e-14 ..
    // 1e-13), so 1e-9; its iterations are active-set changes, about one per active side plus the drops.
    for (const auto& g : generated_qps()) {
        if (g.is_float) continue;
        SCOPED_TRACE(g.name + " N=" + std::to_string(g.N));
        const bool active_set = g.method == "active_set";
        const int rows = g.N * g.ng;
        std::mt19937 rng(100 + g.N);
        int worst_it = 0;
        for (int t = 0; t < 20; ++t) {
            const QpProblem p = random_qp(g.N, g.nz, g.nu, g.ng, rng);
            const QpResult s = g.solve(p, active_set ? 10 * rows : 100, 1e-10);
            ASSERT_EQ(s.status, 0) << "trial " << t << " after " << s.iterations << " iterations";
            const KktResiduals k = qp_kkt(p, s);
            EXPECT_LE(k.worst(), active_set ? 1e-9 : 1e-7) << "trial " << t << ": stat " << k.stationarity << " dyn " << k.dynamics
                                       << " primal " << k.primal << " dual " << k.dual << " comp " << k.complementarity;
            worst_it = std::max(worst_it, s.iterations);
        }
        if (active_set)
            EXPECT_LE(worst_it, rows) << "rows " << rows;  // measured up to 0.8 per row (rqa30); more flags cycling
        else
            EXPECT_LE(worst_it, 60);  // Mehrotra typically needs 10-25 here; 60 flags a loss of convergence
        std::printf("%s: worst %d iterations, %d rows\n", g.name.c_str(), worst_it, rows);
    }
}

TEST(GeneratedQp, UnconstrainedQpEqualsTheDenseSolution) {
    // Without rows the IPM reduces to one Riccati solve: equal to a dense LU solve of the KKT system to
    // rounding (1e-9 relative to max(1, |x|), condition numbers here are below 1e4).
    for (const auto& g : generated_qps()) {
        if (g.is_float) continue;
        SCOPED_TRACE(g.name);
        std::mt19937 rng(7 + g.N);
        for (int t = 0; t < 5; ++t) {
            QpProblem p = random_qp(g.N, g.nz, g.nu, g.ng, rng);
            remove_rows(p);
            p.dz0 = Eigen::VectorXd::Random(g.nz);
            const QpResult s = g.solve(p, 10, 1e-12);
            ASSERT_EQ(s.status, 0);
            const QpResult d = dense_unconstrained(p);
            for (int i = 0; i <= g.N; ++i)
                EXPECT_LE((s.dz[i] - d.dz[i]).cwiseAbs().maxCoeff() / std::max(1.0, d.dz[i].cwiseAbs().maxCoeff()), 1e-9);
            for (int i = 0; i < g.N; ++i)
                EXPECT_LE((s.du[i] - d.du[i]).cwiseAbs().maxCoeff() / std::max(1.0, d.du[i].cwiseAbs().maxCoeff()), 1e-9);
        }
    }
}

TEST(GeneratedQp, WeaklyActiveBoundsStillConverge) {
    // Bounds placed exactly at the unconstrained optimum: active with zero multiplier (degenerate).
    // Interior-point methods converge more slowly there; the KKT residuals must still reach 1e-6.
    for (const auto& g : generated_qps()) {
        if (g.is_float) continue;
        SCOPED_TRACE(g.name);
        std::mt19937 rng(31 + g.N);
        QpProblem p = random_qp(g.N, g.nz, g.nu, g.ng, rng);
        remove_rows(p);
        const QpResult d = dense_unconstrained(p);
        for (int i = 0; i < g.N; ++i) {
            const Eigen::VectorXd v = p.C[i] * d.dz[i] + p.D[i] * d.du[i];
            for (int j = 0; j < g.ng; ++j) {
                p.has_lg[i][j] = 1;
                p.lg[i](j) = v(j);          // weakly active from below
                p.has_ug[i][j] = j % 2;
                p.ug[i](j) = v(j) + 1.0;    // inactive
            }
        }
        const QpResult s = g.solve(p, 200, 1e-10);
        EXPECT_EQ(s.status, 0);
        EXPECT_LE(qp_kkt(p, s).worst(), 1e-6);
        // and the solution is the unconstrained one (the bounds do not bind)
        for (int i = 0; i < g.N; ++i) EXPECT_LE((s.du[i] - d.du[i]).cwiseAbs().maxCoeff(), 1e-4);
    }
}

TEST(GeneratedQp, InfeasibleQpReportsItAndStaysFinite) {
    for (const auto& g : generated_qps()) {
        if (g.is_float) continue;
        SCOPED_TRACE(g.name);
        std::mt19937 rng(5);
        QpProblem p = random_qp(g.N, g.nz, g.nu, g.ng, rng);
        // row 0 of stage 0 must be >= 1 and <= -1, hard
        p.has_lg[0][0] = p.has_ug[0][0] = 1;
        p.soft[0][0] = 0;
        p.lg[0](0) = 1.0;
        p.ug[0](0) = -1.0;
        const QpResult s = g.solve(p, 50, 1e-10);
        EXPECT_NE(s.status, 0);
        for (int i = 0; i < g.N; ++i) EXPECT_TRUE(s.du[i].allFinite());
    }
}

namespace {

// the twins of tests/CMakeLists.txt: rqr<tag> (riccati) and rqc<tag> (condensed)
const GeneratedQp* find_qp(const std::string& name) {
    for (const auto& q : generated_qps())
        if (q.name == name) return &q;
    return nullptr;
}

}  // namespace

TEST(GeneratedQp, EveryMethodIsCompiledInForEveryHorizon) {
    for (const char* tag : {"1", "2", "3", "5", "10", "20", "30", "f3"}) {
        EXPECT_NE(find_qp(std::string("rqr") + tag), nullptr) << tag;
        EXPECT_NE(find_qp(std::string("rqc") + tag), nullptr) << tag;
        EXPECT_NE(find_qp(std::string("rqa") + tag), nullptr) << tag;
    }
}

TEST(GeneratedQp, AllMethodsAgreeOnTheSameProblems) {
    // All methods solve the same strictly convex QP: the primal solution is unique, so the condensed
    // interior point and the active set agree with the Riccati method to the accuracy the KKT residuals
    // allow (1e-10 residuals, condition numbers below ~1e4: 1e-6). The multipliers are unique too where
    // the active rows are independent, which random data makes likely; they are compared at a looser
    // 1e-5 relative to their size.
    for (const char* other : {"rqc", "rqa"})
        for (const char* tag : {"1", "2", "3", "5", "10", "20", "30"}) {
            const GeneratedQp* r = find_qp(std::string("rqr") + tag);
            const GeneratedQp* c = find_qp(std::string(other) + tag);
            ASSERT_TRUE(r && c) << other << tag;
            ASSERT_EQ(r->N, c->N);
            ASSERT_EQ(r->nz, c->nz);
            SCOPED_TRACE(c->name);
            std::mt19937 rng(900 + r->N);
            for (int t = 0; t < 10; ++t) {
                const QpProblem p = random_qp(r->N, r->nz, r->nu, r->ng, rng);  // (feasible for its dz0 = 0)
                const QpResult a = r->solve(p, 100, 1e-11), b = c->solve(p, 1000, 1e-11);
                ASSERT_EQ(a.status, 0) << "riccati, trial " << t;
                ASSERT_EQ(b.status, 0) << c->method << ", trial " << t;
                EXPECT_LE(qp_kkt(p, b).worst(), 1e-7) << "trial " << t;
                double du = 0, dz = 0, lam = 0, lam_scale = 1;
                for (int i = 0; i < r->N; ++i) {
                    du = std::max(du, (a.du[i] - b.du[i]).cwiseAbs().maxCoeff());
                    lam = std::max({lam, (a.lam_lg[i] - b.lam_lg[i]).cwiseAbs().maxCoeff(), (a.lam_ug[i] - b.lam_ug[i]).cwiseAbs().maxCoeff()});
                    lam_scale = std::max({lam_scale, a.lam_lg[i].cwiseAbs().maxCoeff(), a.lam_ug[i].cwiseAbs().maxCoeff()});
                }
                for (int i = 0; i <= r->N; ++i) dz = std::max(dz, (a.dz[i] - b.dz[i]).cwiseAbs().maxCoeff());
                EXPECT_LE(du, 1e-6) << "trial " << t;
                EXPECT_LE(dz, 1e-6) << "trial " << t;
                EXPECT_LE(lam / lam_scale, 1e-5) << "trial " << t;
            }
        }
}

TEST(GeneratedQp, HessianGivenAsFactorGivesTheSameSolution) {
    // The same QP with its Hessians as Q, S, R or as factor plus remainder (hessian_factor; the adapter
    // then fills Q, S, R with NaN, so any read of them would show), solved by qp_solve and by
    // qp_prepare + qp_solve_prepared. Every stage's Hessian matters: dz0 is nonzero (stage 0's dz enters),
    // Sd and Rd are dense. The factor solution must satisfy the KKT conditions of the Q, S, R problem
    // (1e-9: both are solved to 1e-11, and the two forms of H differ by rounding, summed in another
    // order). Against the Q, S, R solve it is compared entry by entry: the largest difference measured
    // over these problems is 1.6e-8 (Riccati and condensed, N = 20, a weakly active side), and the bound
    // 1e-7 is that with a margin of 6, below the 1e-6 at which different methods are compared
    // (AllMethodsAgreeOnTheSameProblems); a Hessian term left out shows as 1e-2 and more. The dynamics
    // multipliers are compared too: the condensed methods compute them with the factor's product. Half
    // the problems have an all-zero terminal factor (no terminal cost).
    for (const char* method : {"rqr", "rqc", "rqa"})
        for (const char* tag : {"1", "2", "3", "5", "10", "20", "30"}) {
            const GeneratedQp* g = find_qp(std::string(method) + tag);
            ASSERT_NE(g, nullptr) << method << tag;
            SCOPED_TRACE(g->name);
            std::mt19937 rng(4200 + g->N);
            for (int t = 0; t < 6; ++t) {
                QpProblem pf = with_hessian_factor(random_qp(g->N, g->nz, g->nu, g->ng, rng, 1.0, 0.5), g->nl, t % 2 == 1, rng);
                pf.skip_dynamics_multipliers = false;
                const QpProblem plain = without_hessian_factor(pf);
                const QpResult a = g->solve(plain, 1000, 1e-11), b = g->solve(pf, 1000, 1e-11),
                               c = g->solve_prepared(pf, pf, 1000, 1e-11);
                ASSERT_EQ(a.status, 0) << "Q, S, R; trial " << t;
                ASSERT_EQ(b.status, 0) << "factor; trial " << t;
                ASSERT_EQ(c.status, 0) << "factor, prepared; trial " << t;
                EXPECT_LE(qp_kkt(plain, b).worst(), 1e-9) << "trial " << t;
                for (const QpResult* f : {&b, &c}) {
                    double d = 0;
                    for (int i = 0; i < g->N; ++i)
                        d = std::max({d, (a.du[i] - f->du[i]).cwiseAbs().maxCoeff(), (a.pi[i] - f->pi[i]).cwiseAbs().maxCoeff(),
                                      (a.lam_lg[i] - f->lam_lg[i]).cwiseAbs().maxCoeff(), (a.lam_ug[i] - f->lam_ug[i]).cwiseAbs().maxCoeff()});
                    for (int i = 0; i <= g->N; ++i) d = std::max(d, (a.dz[i] - f->dz[i]).cwiseAbs().maxCoeff());
                    EXPECT_LE(d, 1e-7) << (f == &b ? "solve" : "prepared") << ", trial " << t;
                }
            }
        }
}

TEST(GeneratedQp, ActiveSetFreesSoftSlacksOnlyBeyondTheLinearPenalty) {
    // A soft side's slack starts fixed at 0 and becomes an unknown when the side's multiplier passes
    // its linear penalty z. With bounds squeezed to 0.3 of their width many soft rows are violated:
    // every solution must then satisfy the soft-slack KKT conditions (1e-9, the method is exact up to
    // rounding): a positive slack exactly where lam = z + Z s > z, lam <= z where the slack is 0.
    for (const char* tag : {"3", "10"}) {
        const GeneratedQp* g = find_qp(std::string("rqa") + tag);
        ASSERT_NE(g, nullptr) << tag;
        SCOPED_TRACE(g->name);
        std::mt19937 rng(555);
        int positive = 0, at_bound_active = 0;
        for (int t = 0; t < 20; ++t) {
            QpProblem p = random_qp(g->N, g->nz, g->nu, g->ng, rng, 0.3);
            for (int i = 0; i < g->N; ++i)
                for (int j = 0; j < g->ng; ++j)
                    if (p.soft[i][j]) p.zl[i](j) = p.zu[i](j) = j % 2 ? 2.0 : 0.01;  // small z: slacks free early
            const QpResult s = g->solve(p, 1000, 1e-11);
            ASSERT_EQ(s.status, 0) << "trial " << t;
            EXPECT_LE(qp_kkt(p, s).worst(), 1e-9) << "trial " << t;
            for (int i = 0; i < g->N; ++i)
                for (int j = 0; j < g->ng; ++j) {
                    if (!p.soft[i][j]) continue;
                    for (int side = 0; side < 2; ++side) {
                        const double sl = side ? s.su[i](j) : s.sl[i](j), lam = side ? s.lam_ug[i](j) : s.lam_lg[i](j);
                        const double z = side ? p.zu[i](j) : p.zl[i](j), Z = side ? p.Zu[i](j) : p.Zl[i](j);
                        if (sl > 1e-9) {  // (a freed slack at its bound may keep a few units of rounding)
                            ++positive;
                            EXPECT_NEAR(lam, z + Z * sl, 1e-9) << "trial " << t;
                        } else {
                            at_bound_active += lam > 1e-9;
                            EXPECT_LE(lam, z + Z * sl + 1e-9) << "trial " << t;
                        }
                    }
                }
        }
        std::printf("%s: %d positive soft slacks, %d soft sides held at their bound with 0 < lam <= z\n", g->name.c_str(), positive, at_bound_active);
        EXPECT_GT(positive, 0);         // the freeing path is exercised
        EXPECT_GT(at_bound_active, 0);  // and soft sides held at their bound with 0 < lam <= z
    }
}

TEST(GeneratedQp, ActiveSetHotStartFromAnyStructContentsIsCorrect) {
    // The hot start reads the last solve's active set from the struct; entries out of range, repeated
    // or not fitting the QP are skipped, and a start that is not dual feasible falls back to cold. From
    // such contents (and NaN multipliers) the solution must be the fresh one: the QP is strictly convex,
    // and the method exact up to rounding (1e-9).
    for (const char* tag : {"1", "3", "10"}) {
        const GeneratedQp* g = find_qp(std::string("rqa") + tag);
        ASSERT_NE(g, nullptr) << tag;
        SCOPED_TRACE(g->name);
        std::mt19937 rng(31);
        for (int t = 0; t < 10; ++t) {
            const QpProblem first = random_qp(g->N, g->nz, g->nu, g->ng, rng), second = random_qp(g->N, g->nz, g->nu, g->ng, rng);
            const QpResult fresh = g->solve(second, 1000, 1e-10);
            const QpResult hot = g->solve_after(first, second, 1000, 1e-10, 1, true);
            ASSERT_EQ(fresh.status, 0) << "trial " << t;
            ASSERT_EQ(hot.status, 0) << "trial " << t;
            double d = 0;
            for (int i = 0; i < g->N; ++i) d = std::max(d, (fresh.du[i] - hot.du[i]).cwiseAbs().maxCoeff());
            EXPECT_LE(d, 1e-9) << "trial " << t;
            EXPECT_LE(qp_kkt(second, hot).worst(), 1e-9) << "trial " << t;
        }
    }
}

TEST(GeneratedQp, CondensedQpIsExactWithoutRows) {
    // no rows: the condensed IPM takes one Newton step on the unconstrained QP; its dynamics hold exactly
    // (the states are computed from them) and its multipliers satisfy the stationarity in dz
    // (the active set has nothing to add: 0 iterations, the unconstrained minimum)
    for (const char* method : {"rqc", "rqa"})
    for (const char* tag : {"1", "3", "10", "30"}) {
        const GeneratedQp* c = find_qp(std::string(method) + tag);
        ASSERT_NE(c, nullptr);
        SCOPED_TRACE(c->name);
        std::mt19937 rng(77);
        QpProblem p = random_qp(c->N, c->nz, c->nu, c->ng, rng);
        remove_rows(p);
        p.dz0 = Eigen::VectorXd::Random(c->nz);
        const QpResult s = c->solve(p, 5, 1e-12);
        ASSERT_EQ(s.status, 0);
        EXPECT_LE(s.iterations, c->method == "active_set" ? 0 : 2);
        const KktResiduals k = qp_kkt(p, s);
        EXPECT_LE(k.dynamics, 1e-12);
        EXPECT_LE(k.stationarity, 1e-8);
    }
}

TEST(GeneratedQp, PreparedSolveUsesTheVectorsGivenAfterPrepare) {
    // qp_prepare reads the matrices only; qp_solve_prepared must use the dz0, b, q, r and bounds set
    // after it. Prepared on a problem with other vectors, it must give what qp_solve gives on the
    // final problem: the same arithmetic up to the order of the condensed gradient's sums, so the
    // solutions agree to 1e-9 (double; residual tolerance 1e-11) and the iteration counts exactly.
    for (const char* method : {"rqr", "rqc", "rqa"})
        for (const char* tag : {"1", "3", "10"}) {
            const GeneratedQp* g = find_qp(std::string(method) + tag);
            ASSERT_NE(g, nullptr) << method << tag;
            SCOPED_TRACE(g->name);
            std::mt19937 rng(4242);
            const QpProblem p = random_qp(g->N, g->nz, g->nu, g->ng, rng);
            QpProblem other = random_qp(g->N, g->nz, g->nu, g->ng, rng);
            other.A = p.A, other.B = p.B, other.Q = p.Q, other.S = p.S, other.R = p.R, other.C = p.C, other.D = p.D;
            other.dz0 = Eigen::VectorXd::Random(g->nz);
            const QpResult a = g->solve(p, 100, 1e-11), b = g->solve_prepared(other, p, 100, 1e-11);
            ASSERT_EQ(a.status, 0);
            ASSERT_EQ(b.status, 0);
            EXPECT_EQ(a.iterations, b.iterations);
            double d = 0;
            for (int i = 0; i < g->N; ++i) d = std::max(d, (a.du[i] - b.du[i]).cwiseAbs().maxCoeff());
            for (int i = 0; i <= g->N; ++i) d = std::max(d, (a.dz[i] - b.dz[i]).cwiseAbs().maxCoeff());
            EXPECT_LE(d, 1e-9);
        }
}

namespace {

// The QP of the next SQP iteration, as far as the warm start is concerned: the same matrices, the
// gradients moved by 5 % of their typical size and every bound moved outwards by up to 5 % (so the
// first QP's feasible trajectory stays feasible and the problem solvable; the active set changes).
QpProblem nearby(const QpProblem& p, std::mt19937& rng) {
    std::normal_distribution<double> n01(0, 1);
    auto move = [&](Eigen::VectorXd& v) { for (int a = 0; a < v.size(); ++a) v(a) += 0.01 * n01(rng); };
    QpProblem n = p;
    for (int i = 0; i <= p.N; ++i) {
        move(n.q[i]);
        if (i == p.N) break;
        move(n.r[i]);
        for (int j = 0; j < p.ng; ++j) {
            n.lg[i](j) -= 0.01 * std::abs(n01(rng));
            n.ug[i](j) += 0.01 * std::abs(n01(rng));
        }
    }
    return n;
}

}  // namespace

TEST(GeneratedQp, WarmStartReachesTheColdSolutionInFewerIterations) {
    // Two QPs in a row in one struct, as in an SQP: the second solved cold and warm-started from the
    // first one's multipliers. The warm solution must satisfy the KKT conditions as a cold one does
    // (1e-7, see RandomQpsSatisfyTheKktConditions) and agree with the cold solution to 1e-6 (residual
    // tolerance 1e-10 and a unique minimiser; weakly active rows of these random QPs amplify the
    // difference to up to 4e-7, measured), and over 20 pairs the warm starts must save iterations:
    // measured 14-21 % fewer (Riccati and condensed alike; the floor of 0.1 on the start values and the
    // tight tolerance limit it; the active set hot-starts from the last active set instead); the bound
    // of 10 % leaves room for other compilers but fails if the warm
    // start is ignored or counterproductive. warm_start = 0 must ignore what the
    // struct holds: the same iterations and the same numbers as a fresh solve.
    for (const char* method : {"rqr", "rqc", "rqa"})
        for (const char* tag : {"1", "3", "10"}) {
            const GeneratedQp* g = find_qp(std::string(method) + tag);
            ASSERT_NE(g, nullptr) << method << tag;
            SCOPED_TRACE(g->name);
            std::mt19937 rng(2027);
            int cold_iterations = 0, warm_iterations = 0;
            for (int t = 0; t < 20; ++t) {
                const QpProblem first = random_qp(g->N, g->nz, g->nu, g->ng, rng), second = nearby(first, rng);
                const QpResult fresh = g->solve(second, 100, 1e-10);
                const QpResult cold = g->solve_after(first, second, 100, 1e-10, 0, false);
                const QpResult warm = g->solve_after(first, second, 100, 1e-10, 1, false);
                ASSERT_EQ(fresh.status, 0) << "trial " << t;
                ASSERT_EQ(cold.status, 0) << "trial " << t;
                ASSERT_EQ(warm.status, 0) << "trial " << t;
                EXPECT_EQ(cold.iterations, fresh.iterations) << "trial " << t;
                double d_cold = 0, d_warm = 0;
                for (int i = 0; i < g->N; ++i) {
                    d_cold = std::max(d_cold, (cold.du[i] - fresh.du[i]).cwiseAbs().maxCoeff());
                    d_warm = std::max(d_warm, (warm.du[i] - fresh.du[i]).cwiseAbs().maxCoeff());
                }
                EXPECT_EQ(d_cold, 0.0) << "trial " << t;
                EXPECT_LE(d_warm, 1e-6) << "trial " << t;
                EXPECT_LE(qp_kkt(second, warm).worst(), 1e-7) << "trial " << t;
                cold_iterations += cold.iterations;
                warm_iterations += warm.iterations;
            }
            std::printf("%s: %d iterations cold, %d warm\n", g->name.c_str(), cold_iterations, warm_iterations);
            // (the active set's hot start: 17-28 % fewer changes at N = 3 and 10; at N = 1 the 20 QPs
            // need 9 changes cold and the re-added constraints count as changes: nothing to save)
            if (g->method != "active_set" || g->N > 1)
                EXPECT_LE(warm_iterations, 0.9 * cold_iterations);
        }
}

TEST(GeneratedQp, WarmStartFromNonFiniteMultipliersStillSolves) {
    // warm_start = 1 on a struct whose multipliers and soft slacks are NaN: every start value takes the
    // floor (0.1), the start stays interior and the QP is solved to the same solution (1e-7, as above).
    for (const char* method : {"rqr", "rqc"}) {
        const GeneratedQp* g = find_qp(std::string(method) + "3");
        ASSERT_NE(g, nullptr) << method;
        SCOPED_TRACE(g->name);
        std::mt19937 rng(9);
        const QpProblem first = random_qp(g->N, g->nz, g->nu, g->ng, rng), second = nearby(first, rng);
        const QpResult fresh = g->solve(second, 100, 1e-10), warm = g->solve_after(first, second, 100, 1e-10, 1, true);
        ASSERT_EQ(warm.status, 0);
        double d = 0;
        for (int i = 0; i < g->N; ++i) d = std::max(d, (warm.du[i] - fresh.du[i]).cwiseAbs().maxCoeff());
        EXPECT_LE(d, 1e-7);
    }
}

TEST(GeneratedQp, CondensedMethodTurnsInputRowsIntoSimpleBounds) {
    // On QPs with the Δu augmentation's structure the condensed method solves in the cumulative inputs
    // v_i = du_0 + .. + du_i, where every input row has one nonzero entry (N NU simple rows); with rate
    // rows as well, the plain du has as many simple rows (the rate rows, plus stage 0's input rows) and
    // is kept. Either way the solution must satisfy the KKT conditions (1e-7, as in
    // RandomQpsSatisfyTheKktConditions) and agree with the Riccati method's (1e-6, as in
    // RiccatiAndCondensedAgreeOnTheSameProblems), which does not use the structure.
    int rate_cases = 0;
    for (const char* tag : {"1", "2", "3", "5", "10", "30"}) {
        const GeneratedQp* r = find_qp(std::string("rqr") + tag);
        const GeneratedQp* c = find_qp(std::string("rqc") + tag);
        ASSERT_TRUE(r && c) << tag;
        ASSERT_GT(c->nz, c->nu);
        ASSERT_GE(c->ng, c->nu);
        SCOPED_TRACE(c->name);
        std::mt19937 rng(31 + c->N);
        for (const bool rates : {false, true}) {
            if (rates && c->ng < 2 * c->nu) continue;
            rate_cases += rates;
            for (int t = 0; t < 5; ++t) {
                const QpProblem p = augmented_qp(c->N, c->nz, c->nu, c->ng, rates, rng);
                const QpResult a = r->solve(p, 100, 1e-10), b = c->solve(p, 100, 1e-10);
                ASSERT_EQ(a.status, 0) << "riccati, trial " << t << (rates ? " (rate rows)" : "");
                ASSERT_EQ(b.status, 0) << "condensed, trial " << t << (rates ? " (rate rows)" : "");
                EXPECT_EQ(b.cumulative, rates ? 0 : (c->N > 1 ? 1 : 0)) << "trial " << t;
                // (with one input, a random row of stage 0 has one entry too and counts as simple)
                const int simple = rates ? (c->N + 1) * c->nu : c->N * c->nu;
                if (c->nu > 1) EXPECT_EQ(b.simple_rows, simple) << "trial " << t;
                else EXPECT_GE(b.simple_rows, simple) << "trial " << t;
                EXPECT_LE(qp_kkt(p, b).worst(), 1e-7) << "trial " << t;
                double d = 0;
                for (int i = 0; i < c->N; ++i) d = std::max(d, (a.du[i] - b.du[i]).cwiseAbs().maxCoeff());
                EXPECT_LE(d, 1e-6) << "trial " << t;
            }
        }
    }
    EXPECT_GT(rate_cases, 0);  // some test QP must have room for the rate rows
}

TEST(GeneratedQp, SkippingTheDynamicsMultipliersChangesNothingElse) {
    // The SQP sets skip_dynamics_multipliers (it never reads pi). Every other result must be the very
    // same numbers (==: the flag only leaves out the adjoint recursion after the solve); the condensed
    // methods then leave pi as the zeroed struct had it, the Riccati method computes it anyway.
    for (const auto& g : generated_qps()) {
        SCOPED_TRACE(g.name);
        std::mt19937 rng(1500 + g.N);
        QpProblem p = random_qp(g.N, g.nz, g.nu, g.ng, rng);
        const int iters = g.method == "active_set" ? 10 * g.N * g.ng : 100;
        const double tol = g.is_float ? 1e-4 : 1e-10;
        const QpResult full = g.solve(p, iters, tol);
        p.skip_dynamics_multipliers = true;
        const QpResult skip = g.solve(p, iters, tol);
        EXPECT_EQ(skip.status, full.status);
        EXPECT_EQ(skip.iterations, full.iterations);
        for (int i = 0; i < g.N; ++i) {
            EXPECT_EQ(skip.du[i], full.du[i]);
            EXPECT_EQ(skip.lam_lg[i], full.lam_lg[i]);
            EXPECT_EQ(skip.lam_ug[i], full.lam_ug[i]);
            EXPECT_EQ(skip.sl[i], full.sl[i]);
            EXPECT_EQ(skip.su[i], full.su[i]);
            if (g.method == "riccati")
                EXPECT_EQ(skip.pi[i], full.pi[i]);
            else
                EXPECT_EQ(skip.pi[i], Eigen::VectorXd::Zero(g.nz));
        }
        for (int i = 0; i <= g.N; ++i) EXPECT_EQ(skip.dz[i], full.dz[i]);
    }
}

namespace {

// A QP recorded from a solver as its QP struct held it (tests/data/*.json: dimensions, tolerances and the
// struct's fields in C order, the Hessian as factor and remainder, and with warm_start = 1 the warm
// start it received). Q, S, R
// are formed from the factor for the KKT check; the adapter passes the factor only.
struct RecordedQp {
    QpProblem p;
    int nl = 0;  // rows of the Hessian factor (<NAME>_QP_NL)
    double tolerance = 0;
    int max_iterations = 0;
};

RecordedQp parse_recorded_qp(const nlohmann::json& j, const std::string& file) {
    RecordedQp rec;
    QpProblem& p = rec.p;
    p.N = j.at("N");
    p.nz = j.at("NZ");
    p.nu = j.at("NU");
    p.ng = j.at("NG");
    const int nl = rec.nl = j.at("NL");
    rec.tolerance = j.at("tolerance");
    rec.max_iterations = j.at("max_iterations");
    p.complementarity_tolerance = j.at("complementarity_tolerance");
    const auto field = [&](const char* name, size_t n) {
        const std::vector<double> v = j.at(name).get<std::vector<double>>();
        if (v.size() != n)
            throw std::runtime_error("tests/data/" + file + ": " + name + " has " + std::to_string(v.size()) + " values, expected " +
                                     std::to_string(n));
        return v;
    };
    const auto matrices = [&](const char* name, int count, int rows, int cols) {
        const std::vector<double> v = field(name, static_cast<size_t>(count * rows * cols));
        std::vector<Eigen::MatrixXd> m;
        for (int i = 0; i < count; ++i) {
            Eigen::MatrixXd a(rows, cols);
            for (int r = 0; r < rows; ++r)
                for (int c = 0; c < cols; ++c) a(r, c) = v[static_cast<size_t>((i * rows + r) * cols + c)];
            m.push_back(a);
        }
        return m;
    };
    const auto vectors = [&](const char* name, int count, int n) {
        std::vector<Eigen::VectorXd> out;
        for (const Eigen::MatrixXd& m : matrices(name, count, 1, n)) out.push_back(m.row(0).transpose());
        return out;
    };
    const auto flags = [&](const char* name) {
        const std::vector<double> v = field(name, static_cast<size_t>(p.N * p.ng));
        std::vector<std::vector<int>> f(static_cast<size_t>(p.N));
        for (int i = 0; i < p.N; ++i)
            for (int g = 0; g < p.ng; ++g) {
                const double x = v[static_cast<size_t>(i * p.ng + g)];
                if (x != 0 && x != 1) throw std::runtime_error("tests/data/" + file + ": " + name + " holds " + std::to_string(x) + ", expected 0 or 1");
                f[static_cast<size_t>(i)].push_back(static_cast<int>(x));
            }
        return f;
    };
    p.A = matrices("A", p.N, p.nz, p.nz);
    p.B = matrices("B", p.N, p.nz, p.nu);
    p.C = matrices("C", p.N, p.ng, p.nz);
    p.D = matrices("D", p.N, p.ng, p.nu);
    p.b = vectors("b", p.N, p.nz);
    p.q = vectors("q", p.N + 1, p.nz);
    p.r = vectors("r", p.N, p.nu);
    p.lg = vectors("lg", p.N, p.ng);
    p.ug = vectors("ug", p.N, p.ng);
    p.zl = vectors("zl", p.N, p.ng);
    p.zu = vectors("zu", p.N, p.ng);
    p.Zl = vectors("Zl", p.N, p.ng);
    p.Zu = vectors("Zu", p.N, p.ng);
    p.has_lg = flags("has_lg");
    p.has_ug = flags("has_ug");
    p.soft = flags("soft");
    p.dz0 = vectors("dz0", 1, p.nz)[0];
    p.Lz = matrices("Lz", p.N + 1, nl, p.nz);
    p.Lu = matrices("Lu", p.N, nl, p.nu);
    p.Qd = vectors("Qd", p.N + 1, p.nz);
    p.Sd = matrices("Sd", p.N, p.nu, p.nz);
    p.Rd = matrices("Rd", p.N, p.nu, p.nu);
    for (int i = 0; i <= p.N; ++i) {
        Eigen::MatrixXd q = p.Lz[i].transpose() * p.Lz[i];
        q.diagonal() += p.Qd[i];
        p.Q.push_back(q);
        if (i == p.N) break;
        p.S.push_back(p.Lu[i].transpose() * p.Lz[i] + p.Sd[i]);
        p.R.push_back(p.Lu[i].transpose() * p.Lu[i] + p.Rd[i]);
    }
    const nlohmann::json& warm = j.at("warm_start");
    if (warm.is_boolean() ? warm.get<bool>() : warm.get<int>() == 1) {
        p.warm_lam_lg = vectors("lam_lg", p.N, p.ng);
        p.warm_lam_ug = vectors("lam_ug", p.N, p.ng);
        p.warm_sl = vectors("sl", p.N, p.ng);
        p.warm_su = vectors("su", p.N, p.ng);
    }
    return rec;
}

RecordedQp recorded_qp(const std::string& file) {
    std::ifstream in(std::string(NMPCGEN_TEST_DATA) + "/" + file);
    if (!in) throw std::runtime_error("cannot read tests/data/" + file);
    try {
        return parse_recorded_qp(nlohmann::json::parse(in), file);
    } catch (const nlohmann::json::exception& e) {
        throw std::runtime_error("tests/data/" + file + ": " + e.what());
    }
}

// The generated QP of that name, if it is compiled in and solves QPs of the recorded one's dimensions
// (fill() indexes by its sizes); otherwise a test failure and nullptr.
const GeneratedQp* qp_for(const char* name, const RecordedQp& rec) {
    const GeneratedQp* g = find_qp(name);
    if (g == nullptr) {
        ADD_FAILURE() << name << " is not compiled into qp_tests";
        return nullptr;
    }
    if (g->N != rec.p.N || g->nz != rec.p.nz || g->nu != rec.p.nu || g->ng != rec.p.ng || g->nl != rec.nl) {
        ADD_FAILURE() << name << " has N, NZ, NU, NG, NL = " << g->N << ", " << g->nz << ", " << g->nu << ", " << g->ng << ", " << g->nl
                      << "; the recorded QP " << rec.p.N << ", " << rec.p.nz << ", " << rec.p.nu << ", " << rec.p.ng << ", " << rec.nl;
        return nullptr;
    }
    return g;
}

double du_difference(const QpResult& a, const QpResult& b) {
    double d = 0;
    for (size_t i = 0; i < a.du.size(); ++i) d = std::max(d, (a.du[i] - b.du[i]).cwiseAbs().maxCoeff());
    return d;
}

// The recorded QP solved by the double Riccati method (hcci_qr) to 1e-10, mu's target at that tolerance:
// the solution the float methods are measured against (float's values are exact in double)
void solve_in_double(const RecordedQp& rec, QpResult* out) {
    const GeneratedQp* exact = qp_for("hcci_qr", rec);
    ASSERT_NE(exact, nullptr);
    QpProblem tight = rec.p;
    tight.complementarity_tolerance = 0;
    *out = exact->solve(tight, 100, 1e-10);
    ASSERT_EQ(out->status, 0);
}

// Bounds on what the float interior points (hcci_qrf, hcci_qcf) return for a recorded QP they cannot
// solve to its tolerance: QP_STALLED within max_iterations, the KKT residual (in double) and du's
// distance to solve_in_double's solution
struct StallBounds {
    int max_iterations;
    double kkt, du;
};

void expect_float_methods_stall(const RecordedQp& rec, const StallBounds& b) {
    QpResult ref;
    solve_in_double(rec, &ref);
    if (::testing::Test::HasFatalFailure()) return;
    for (const char* name : {"hcci_qrf", "hcci_qcf"}) {
        SCOPED_TRACE(name);
        const GeneratedQp* g = qp_for(name, rec);
        ASSERT_NE(g, nullptr);
        ASSERT_TRUE(g->is_float);
        const QpResult s = g->solve(rec.p, rec.max_iterations, rec.tolerance);
        const double kkt = qp_kkt(rec.p, s).worst(), d = du_difference(s, ref);
        std::printf("%s: status %d after %d iterations, KKT %.2e, |du - double| %.2e\n", name, s.status, s.iterations, kkt, d);
        EXPECT_EQ(s.status, 5);  // QP_STALLED
        EXPECT_LE(s.iterations, b.max_iterations);
        EXPECT_LE(kkt, b.kkt);
        EXPECT_LE(d, b.du);
    }
}

}  // namespace

TEST(GeneratedQp, BlockedPredictorDoesNotMakeTheInteriorPointCycle) {
    // The third QP of the HCCI benchmark's cycle 850 (an IMEP step), warm-started as the SQP did. Its
    // predictor is blocked after 4 % of its step every other iteration, and Mehrotra's corrector built
    // from it raised mu from 1.2e-3 to 3.4e-3: without the safeguard (qp.c, qp_condensed.c) both interior
    // points cycled so until the 30-iteration limit (QP_MAXITER, the solver's QP_FAILURE, with du 0.8
    // from the solution). With it both converge in 14 iterations (measured; bound 18 for other compilers'
    // rounding) to a KKT residual of 8e-8 (bound 1e-6, as for weakly active rows elsewhere here). At the
    // recorded mu target of 1e-8 their du is 8.9e-5 from the active set's exact vertex (generated/hcci):
    // a direction of little curvature next to a bound with a multiplier near 1e-4, the mu / lambda error
    // of docs/formulation.md (bound 2e-4). Solved on to a 1e-13 tolerance they agree with it to 1.8e-11
    // (17 iterations; bounds 1e-9 and 25).
    const RecordedQp rec = recorded_qp("hcci_qp_mehrotra_cycle.json");
    const QpProblem& p = rec.p;
    const double tolerance = rec.tolerance;
    const int max_iterations = rec.max_iterations;
    ASSERT_EQ(max_iterations, 30);
    ASSERT_EQ(tolerance, 1e-8);
    const GeneratedQp* active_set = qp_for("hcci", rec);
    ASSERT_NE(active_set, nullptr);
    const QpResult vertex = active_set->solve(p, 200, tolerance);
    ASSERT_EQ(vertex.status, 0);
    ASSERT_LE(qp_kkt(p, vertex).worst(), 1e-12);
    const auto du_error = [&](const QpResult& s) { return du_difference(s, vertex); };
    QpProblem tight = p;
    tight.complementarity_tolerance = 0;
    for (const char* name : {"hcci_qr", "hcci_qc"}) {
        SCOPED_TRACE(name);
        const GeneratedQp* g = qp_for(name, rec);
        ASSERT_NE(g, nullptr);
        const QpResult s = g->solve(p, max_iterations, tolerance), t = g->solve(tight, 100, 1e-13);
        EXPECT_EQ(s.status, 0);
        EXPECT_LE(s.iterations, 18);
        EXPECT_LE(qp_kkt(p, s).worst(), 1e-6);
        EXPECT_LE(du_error(s), 2e-4);
        EXPECT_EQ(t.status, 0);
        EXPECT_LE(t.iterations, 25);
        EXPECT_LE(du_error(t), 1e-9);
        std::printf("%s: %d iterations, KKT %.2e, |du - active set| %.2e; to 1e-13: %d iterations, %.2e\n", name, s.iterations,
                    qp_kkt(p, s).worst(), du_error(s), t.iterations, du_error(t));
    }
}

TEST(GeneratedQp, FloatInteriorPointStopsWhereItsPrecisionStalls) {
    // A QP of the float HCCI benchmark, solved cold (tests/data/hcci_float_qp_stall.json). From
    // iteration 13 mu is at its target and the primal residuals are met, but the barrier weights lam/t
    // are beyond what float's Newton steps resolve and the dual residual stays between 1e-3 and 1e-2
    // (tolerance 1e-4). Without QP_STALLED (qp.h) the float Riccati method ran to the 30-iteration
    // limit so (QP_MAXITER, KKT residual 6.5e-3) and the condensed one met the tolerance by chance at
    // iteration 20. Now both stop once <NAME>_QP_POLISH_ITERATIONS (3) such iterations have not
    // brought the dual residual below half its value when the count last restarted: QP_STALLED at 18
    // and 17 (measured; bound 20). What they return is
    // as good as the limit's: against the double Riccati method's solution of the same QP (float's
    // values, exactly; to 1e-10) du is 3.4e-4 off in both, as at 30 iterations (bound 1e-3), and the KKT
    // residual, evaluated in double, is 6.8e-4 and 8.2e-4 (bound 1e-2, the SQP accepting a stalled QP
    // within 1e3 x the tolerance: 0.1).
    const RecordedQp rec = recorded_qp("hcci_float_qp_stall.json");
    ASSERT_EQ(rec.max_iterations, 30);
    expect_float_methods_stall(rec, {20, 1e-2, 1e-3});
}

TEST(GeneratedQp, FloatInteriorPointReturnsItsBestIterateWhenTheDualResidualGrows) {
    // A warm-started QP of the float HCCI benchmark (tests/data/hcci_float_qp_diverge.json). Once mu is
    // at its target, float's Newton steps make the dual residual grow out of the band the SQP accepts
    // (1e3 x the tolerance 1e-4, 0.1): the Riccati method stalls at iteration 25 with a KKT residual of
    // 0.24 (evaluated in double), the condensed one at 29 with 5.9e-3. Each returns the best iterate it
    // passed in that band instead (qp_keep_best): KKT residual 2.9e-2 and 1.7e-3 (measured; bound 0.1,
    // the band; without the best iterate the Riccati method's 0.24 was a QP_FAILURE in the SQP). The
    // primal solution is the double Riccati method's (to 1e-10) within 6.4e-7 either way (bound 1e-5):
    // float's trouble here is in the multipliers. Statuses QP_STALLED, iterations at most 30.
    const RecordedQp rec = recorded_qp("hcci_float_qp_diverge.json");
    ASSERT_EQ(rec.max_iterations, 30);
    expect_float_methods_stall(rec, {30, 0.1, 1e-5});
}

TEST(GeneratedQp, RiccatiUsesTheDuStructureAndAgreesWithTheCondensedMethod) {
    // The Riccati method takes the du augmentation's structure (B_i = A_i's last nu columns, A_i's last
    // nu rows unit rows: nmpc_qp_riccati.c) where it holds exactly, as in every HCCI QP, and the
    // general products elsewhere (the random QPs of the tests above). On random QPs built with that
    // structure exactly, the bounds widened to stay feasible, its solution meets the KKT conditions and
    // agrees with the condensed interior point's, which never uses it, to the accuracy the 1e-11
    // residuals allow (as AllMethodsAgreeOnTheSameProblems: 1e-6).
    for (const char* tag : {"1", "3", "10", "30"}) {
        const GeneratedQp* r = find_qp(std::string("rqr") + tag);
        const GeneratedQp* c = find_qp(std::string("rqc") + tag);
        ASSERT_TRUE(r && c) << tag;
        ASSERT_GT(r->nz, r->nu);
        SCOPED_TRACE(r->name);
        std::mt19937 rng(1700 + r->N);
        for (int t = 0; t < 10; ++t) {
            QpProblem p = random_qp(r->N, r->nz, r->nu, r->ng, rng);
            Eigen::VectorXd z = p.dz0;
            for (int i = 0; i < p.N; ++i) {
                p.A[i].bottomRows(p.nu).setZero();
                p.A[i].bottomRightCorner(p.nu, p.nu).setIdentity();
                p.B[i] = p.A[i].rightCols(p.nu);
                // the trajectory with du = 0 keeps 0.1 inside every side
                const Eigen::VectorXd v = p.C[i] * z;
                for (int j = 0; j < p.ng; ++j) {
                    p.lg[i](j) = std::min(p.lg[i](j), v(j) - 0.1);
                    p.ug[i](j) = std::max(p.ug[i](j), v(j) + 0.1);
                }
                z = p.A[i] * z + p.b[i];
            }
            const QpResult a = r->solve(p, 100, 1e-11), b = c->solve(p, 1000, 1e-11);
            ASSERT_EQ(a.status, 0) << "riccati, trial " << t;
            ASSERT_EQ(b.status, 0) << "condensed, trial " << t;
            EXPECT_LE(qp_kkt(p, a).worst(), 1e-7) << "trial " << t;
            double du = 0, dz = 0;
            for (int i = 0; i < r->N; ++i) du = std::max(du, (a.du[i] - b.du[i]).cwiseAbs().maxCoeff());
            for (int i = 0; i <= r->N; ++i) dz = std::max(dz, (a.dz[i] - b.dz[i]).cwiseAbs().maxCoeff());
            EXPECT_LE(du, 1e-6) << "trial " << t;
            EXPECT_LE(dz, 1e-6) << "trial " << t;
        }
    }
}
