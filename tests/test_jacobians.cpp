// The hand-derived Jacobians of the generated C equal Eigen's AutoDiff through the reference model and
// central finite differences of the generated model itself.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/Dense>
#include <unsupported/Eigen/AutoDiff>

#include "model_registry.hpp"
#include "test_points.hpp"

using namespace nmpcgen;

namespace {

using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;

// Reference Jacobians of (x_next, y) with respect to [x; v] by forward-mode AutoDiff.
void autodiff_jacobians(const ReferenceModel& ref, const Eigen::VectorXd& x, const Eigen::VectorXd& v,
                        Eigen::MatrixXd& A, Eigen::MatrixXd& B, Eigen::MatrixXd& C, Eigen::MatrixXd& D) {
    const int nx = ref.nx(), nv = ref.nv(), n = nx + nv;
    VecX<AD> xa(nx), va(nv), xn, y;
    for (int i = 0; i < nx; ++i) xa(i) = AD(x(i), n, i);
    for (int i = 0; i < nv; ++i) va(i) = AD(v(i), n, nx + i);
    ref.step<AD>(xa, va, xn, y);
    A.resize(nx, nx); B.resize(nx, nv); C.resize(ref.ny(), nx); D.resize(ref.ny(), nv);
    auto deriv = [&](const AD& s) { return s.derivatives().size() ? Eigen::VectorXd(s.derivatives()) : Eigen::VectorXd::Zero(n); };
    for (int i = 0; i < nx; ++i) {
        const Eigen::VectorXd g = deriv(xn(i));
        A.row(i) = g.head(nx).transpose();
        B.row(i) = g.tail(nv).transpose();
    }
    for (int i = 0; i < ref.ny(); ++i) {
        const Eigen::VectorXd g = deriv(y(i));
        C.row(i) = g.head(nx).transpose();
        D.row(i) = g.tail(nv).transpose();
    }
}

}  // namespace

TEST(Jacobians, EqualAutoDiffOfTheReference) {
    // Tolerance relative to max(1, |J|): 1e-12 in double (same rounding argument as the values);
    // 2e-5 in float (single-precision arithmetic on float-rounded weights).
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        const ReferenceModel ref(spec);
        PointSampler pts(spec, 5);
        double worst = 0;
        for (int t = 0; t < 50; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input();
            Eigen::MatrixXd A, B, C, D, Ar, Br, Cr, Dr;
            Eigen::VectorXd xn, y;
            m.step_jac(x, v, xn, y, A, B, C, D);
            autodiff_jacobians(ref, x, v, Ar, Br, Cr, Dr);
            worst = std::max({worst, max_rel_dev(A, Ar), max_rel_dev(B, Br), max_rel_dev(C, Cr), max_rel_dev(D, Dr)});
        }
        EXPECT_LE(worst, m.is_float ? 2e-5 : 1e-12);
    }
}

TEST(Jacobians, EqualCentralFiniteDifferencesOfTheGeneratedModel) {
    // Central differences with step h = 1e-6 * max(1, |z|): truncation error h^2 |f'''| / 6, with
    // |f'''| up to ~1e5 on a trained network (steep gates, physical output scales): ~2e-8; rounding
    // ~ 1e-16 / h = 1e-10; tolerance 1e-6 (relative to max(1, |J|)). The exact check is AutoDiff's. Double models only: in
    // float the rounding term (6e-8 / h) swamps any useful step. Random points hit a ReLU or hard-sigmoid
    // kink within h with probability ~1e-6 per evaluation.
    for (const GeneratedModel& m : generated_models()) {
        if (m.is_float) continue;
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        PointSampler pts(spec, 9);
        double worst = 0;
        for (int t = 0; t < 20; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input();
            Eigen::MatrixXd A, B, C, D;
            Eigen::VectorXd xn, y, xp, yp, xm, ym;
            m.step_jac(x, v, xn, y, A, B, C, D);
            Eigen::MatrixXd J(m.nx + m.ny, m.nx + m.nv), Jfd(m.nx + m.ny, m.nx + m.nv);
            J << A, B, C, D;
            for (int j = 0; j < m.nx + m.nv; ++j) {
                Eigen::VectorXd x1 = x, v1 = v, x2 = x, v2 = v;
                const double z = j < m.nx ? x(j) : v(j - m.nx);
                const double h = 1e-6 * std::max(1.0, std::abs(z));
                if (j < m.nx) { x1(j) += h; x2(j) -= h; } else { v1(j - m.nx) += h; v2(j - m.nx) -= h; }
                m.step(x1, v1, xp, yp);
                m.step(x2, v2, xm, ym);
                Jfd.col(j) << (xp - xm) / (2 * h), (yp - ym) / (2 * h);
            }
            worst = std::max(worst, max_rel_dev(J, Jfd));
        }
        EXPECT_LE(worst, 1e-6);
    }
}

TEST(Jacobians, StructureOfTheHcciModel) {
    // Before the LSTM the network depends on v only, so A's columns come from the recurrence alone and
    // C = dy/dx is nonzero only through the hidden states (c enters y only via h(k) = o tanh(c(k))).
    const GeneratedModel* m = find_generated_model("hcci");
    ASSERT_NE(m, nullptr);
    const Spec spec = load_or_die(m->spec_path);
    PointSampler pts(spec, 1);
    Eigen::MatrixXd A, B, C, D;
    Eigen::VectorXd xn, y;
    m->step_jac(pts.state(m->nx), pts.network_input(), xn, y, A, B, C, D);
    // dc'/dc is diagonal: c' = f c + i g with f, i, g independent of c
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j)
            if (i != j) EXPECT_EQ(A(i, j), 0.0);
    EXPECT_GT(B.norm(), 0.0);
    EXPECT_GT(D.norm(), 0.0);
}

// ---- The Jacobian cache (<name>_model.h, docs/performance.md "The Jacobian cache") ----

namespace {

// Equal entry by entry, NaN equal to NaN (a NaN input must come out the same way with and without cache)
bool identical(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
    if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
    for (Eigen::Index i = 0; i < a.size(); ++i)
        if (!(a.data()[i] == b.data()[i] || (std::isnan(a.data()[i]) && std::isnan(b.data()[i])))) return false;
    return true;
}

struct StepJacResult {
    Eigen::VectorXd xn, y;
    Eigen::MatrixXd A, B, C, D;
    bool operator==(const StepJacResult& o) const {
        return identical(xn, o.xn) && identical(y, o.y) && identical(A, o.A) && identical(B, o.B) && identical(C, o.C) &&
               identical(D, o.D);
    }
};

StepJacResult step_jac_of(const GeneratedModel& m, bool cached, const Eigen::VectorXd& x, const Eigen::VectorXd& v) {
    StepJacResult r;
    (cached ? m.step_jac_cached : m.step_jac)(x, v, r.xn, r.y, r.A, r.B, r.C, r.D);
    return r;
}

}  // namespace

TEST(JacobianCache, HitsAndMissesGiveExactlyTheNumbersOfStepJac) {
    // The cache is exact, not an approximation: a block's Jacobian is a function of its ReLU pattern, and
    // a hit takes it from the same kernels' earlier result. So every number must be equal (==, no
    // tolerance) to step_jac's, on a miss, on the hit right after it, and after evictions: 60 points with
    // different patterns cycle through the 4 entries per block, and each is asked again at once (a
    // pattern just stored or found must hit: cache_blocks more hits). One point has a NaN input.
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        PointSampler pts(spec, 6);
        m.cache_reset();
        for (int t = 0; t < 60; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx);
            Eigen::VectorXd v = pts.network_input();
            if (t == 30) v(0) = std::numeric_limits<double>::quiet_NaN();
            const StepJacResult plain = step_jac_of(m, false, x, v);
            EXPECT_TRUE(step_jac_of(m, true, x, v) == plain) << "point " << t << ", first call";
            const auto before = m.cache_counts();
            EXPECT_TRUE(step_jac_of(m, true, x, v) == plain) << "point " << t << ", repeated";
            const auto after = m.cache_counts();
            EXPECT_EQ(after.first - before.first, static_cast<unsigned long>(m.cache_blocks));
            EXPECT_EQ(after.second - before.second, static_cast<unsigned long>(m.cache_blocks)) << "point " << t;
        }
    }
}

TEST(JacobianCache, StepJacIfCachedGivesTheCachedJacobiansOrOnlyTheValuesAndStoresNothing) {
    // step_jac_if_cached: on a point whose patterns are not all cached, x_next and y equal to step's (==)
    // and nothing stored, so that asking again still misses; once step_jac_cached has stored them, the
    // Jacobians equal to step_jac's (==) with one hit per block. Networks without a block always return
    // the Jacobians. 20 points per network, each first asked with an empty cache.
    for (const GeneratedModel& m : generated_models()) {
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        PointSampler pts(spec, 8);
        for (int t = 0; t < 20; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input();
            const StepJacResult plain = step_jac_of(m, false, x, v);
            StepJacResult r;
            m.cache_reset();
            const bool first = m.step_jac_if_cached(x, v, r.xn, r.y, r.A, r.B, r.C, r.D);
            if (m.cache_blocks == 0) {
                EXPECT_TRUE(first);
                EXPECT_TRUE(r == plain) << "point " << t;
                continue;
            }
            EXPECT_FALSE(first) << "point " << t << ": an empty cache has no pattern";
            Eigen::VectorXd xs, ys;
            m.step(x, v, xs, ys);
            EXPECT_TRUE(identical(r.xn, xs) && identical(r.y, ys)) << "point " << t << ": the values of step";
            EXPECT_FALSE(m.step_jac_if_cached(x, v, r.xn, r.y, r.A, r.B, r.C, r.D)) << "point " << t << ": stored nothing";
            EXPECT_EQ(m.cache_counts().second, 0ul);
            step_jac_of(m, true, x, v);  // stores the patterns
            const auto before = m.cache_counts();
            EXPECT_TRUE(m.step_jac_if_cached(x, v, r.xn, r.y, r.A, r.B, r.C, r.D)) << "point " << t;
            EXPECT_TRUE(r == plain) << "point " << t << ": the numbers of step_jac";
            EXPECT_EQ(m.cache_counts().second - before.second, static_cast<unsigned long>(m.cache_blocks));
        }
    }
}

TEST(JacobianCache, StepJacIfCachedMissingOnlyTheTrailBlockGivesTheValuesOfStep) {
    // Networks with both blocks: with the patterns of (x, v) stored, another state x2 at the same input v
    // keeps the lead block's pattern (it sees v alone) and mostly changes the trail block's (after the
    // LSTM). There step_jac_if_cached returns its values from the trail block's value pass instead of
    // calling step(); they must equal step's (==). 40 points per network, at least 10 of them such misses.
    for (const GeneratedModel& m : generated_models()) {
        if (m.cache_blocks != 2) continue;
        SCOPED_TRACE(m.name);
        const Spec spec = load_or_die(m.spec_path);
        PointSampler pts(spec, 9);
        int trail_misses = 0;
        for (int t = 0; t < 40; ++t) {
            const Eigen::VectorXd x = pts.state(m.nx), v = pts.network_input(), x2 = pts.state(m.nx);
            m.cache_reset();
            step_jac_of(m, true, x, v);  // stores the patterns of (x, v)
            const auto before = m.cache_counts();
            StepJacResult r;
            const bool got = m.step_jac_if_cached(x2, v, r.xn, r.y, r.A, r.B, r.C, r.D);
            const auto after = m.cache_counts();
            EXPECT_GE(after.second - before.second, 1ul) << "point " << t << ": the lead block hits";
            if (got) {
                EXPECT_TRUE(r == step_jac_of(m, false, x2, v)) << "point " << t;
                continue;
            }
            ++trail_misses;
            EXPECT_EQ(after.first - before.first, 2ul) << "point " << t << ": both blocks looked up";
            Eigen::VectorXd xs, ys;
            m.step(x2, v, xs, ys);
            EXPECT_TRUE(identical(r.xn, xs) && identical(r.y, ys)) << "point " << t << ": the values of step";
        }
        EXPECT_GE(trail_misses, 10);
    }
}

TEST(JacobianCache, FindsThePiecewiseLinearBlocksOfTheNetwork) {
    // Lead block: dense ReLU/linear layers from the input up to the first LSTM; trail block: every layer
    // after the re-seed point, all dense ReLU/linear (tests/CMakeLists.txt gives the structures).
    const std::pair<const char*, int> expected[] = {{"hcci", 2},         {"rs_pl_blocks", 2}, {"rsf_pl_blocks", 2},
                                                    {"rs_pl_lead_only", 1}, {"rs_pl_linear", 1}, {"rs_pl_trail_only", 1},
                                                    {"rs_lstm_only", 0}};
    for (const auto& [name, blocks] : expected) {
        const GeneratedModel* m = find_generated_model(name);
        ASSERT_NE(m, nullptr) << name;
        EXPECT_EQ(m->cache_blocks, blocks) << name;
    }
}

TEST(JacobianCache, ADifferentPatternMissesAndTheHcciLoopsPatternsRepeat) {
    // HCCI: the same point twice hits both blocks; a point far away (another ReLU pattern) misses at
    // least one of them; a point 1e-9 (relative) from the first shares its patterns and hits.
    const GeneratedModel* m = find_generated_model("hcci");
    ASSERT_NE(m, nullptr);
    const Spec spec = load_or_die(m->spec_path);
    PointSampler pts(spec, 7);
    const Eigen::VectorXd x = pts.state(m->nx), v = pts.network_input();
    m->cache_reset();
    step_jac_of(*m, true, x, v);
    EXPECT_EQ(m->cache_counts(), std::make_pair(2ul, 0ul));
    step_jac_of(*m, true, x, v * (1 + 1e-9));
    EXPECT_EQ(m->cache_counts(), std::make_pair(4ul, 2ul));
    Eigen::VectorXd far = v;
    for (Eigen::Index i = 0; i < far.size(); ++i) far(i) = spec.input_scaling.offset[static_cast<size_t>(i)] - 3 * (v(i) - spec.input_scaling.offset[static_cast<size_t>(i)]);
    step_jac_of(*m, true, x, far);
    EXPECT_EQ(m->cache_counts().first, 6ul);
    EXPECT_LT(m->cache_counts().second, 4ul);
}
