#include "reference_solver.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Sparse>
#include <Eigen/UmfPackSupport>
#include <unsupported/Eigen/AutoDiff>

namespace nmpcgen {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool finite(const Eigen::MatrixXd& m) { return m.allFinite(); }

bool qp_finite(const RefQp& p) {
    bool ok = p.Q_N.allFinite() && p.q_N.allFinite() && p.dz0.allFinite();
    for (int i = 0; i < p.N; ++i)
        ok = ok && p.A[i].allFinite() && p.B[i].allFinite() && p.b[i].allFinite() && p.Q[i].allFinite() &&
             p.S[i].allFinite() && p.R[i].allFinite() && p.q[i].allFinite() && p.r[i].allFinite() &&
             p.C[i].allFinite() && p.D[i].allFinite() && p.lg[i].allFinite() && p.ug[i].allFinite();
    return ok;
}

// ===================================================================================================
// The QP in generic form
//     minimise ½xᵀPx + qᵀx   s.t.  E x = e,  G x ≥ h
// with x = [dz_0, du_0, dz_1, du_1, ..., dz_{N-1}, du_{N-1}, dz_N, soft slacks]. The equalities are
// dz_0 = dz0 and the dynamics written as A dz_i + B du_i − dz_{i+1} = −b_i; every existing side of a
// row is one inequality, and each soft slack adds its bound slack ≥ 0.
struct GenericQp {
    int n = 0, me = 0, m = 0;
    Eigen::SparseMatrix<double> P, E, G;
    Eigen::VectorXd q, e, h;
};

// Where the RefQp's variables and constraints live in the generic form.
struct Layout {
    std::vector<int> oz, ou;                    // offsets of dz_i (N+1) and du_i (N)
    std::vector<std::vector<int>> isl, isu;     // slack variable index per stage and row, or -1
    std::vector<std::vector<int>> glo, gup;     // inequality index of each side, or -1
    std::vector<std::vector<int>> gsl, gsu;     // inequality index of each slack bound, or -1
};

void check_sizes(const RefQp& p) {
    auto bad = [](const std::string& what) { throw std::invalid_argument("RefQp: " + what + " has the wrong size"); };
    const size_t N = static_cast<size_t>(p.N);
    if (p.N < 0 || p.nz < 0 || p.nu < 0 || p.ng < 0) bad("a dimension");
    if (p.A.size() != N || p.B.size() != N || p.b.size() != N || p.Q.size() != N || p.S.size() != N ||
        p.R.size() != N || p.q.size() != N || p.r.size() != N || p.C.size() != N || p.D.size() != N ||
        p.lg.size() != N || p.ug.size() != N || p.has_lower.size() != N || p.has_upper.size() != N ||
        p.soft.size() != N || p.zl.size() != N || p.zu.size() != N || p.Zl.size() != N || p.Zu.size() != N)
        bad("a per-stage list");
    for (size_t i = 0; i < N; ++i) {
        if (p.A[i].rows() != p.nz || p.A[i].cols() != p.nz) bad("A");
        if (p.B[i].rows() != p.nz || p.B[i].cols() != p.nu) bad("B");
        if (p.b[i].size() != p.nz) bad("b");
        if (p.Q[i].rows() != p.nz || p.Q[i].cols() != p.nz) bad("Q");
        if (p.S[i].rows() != p.nu || p.S[i].cols() != p.nz) bad("S");
        if (p.R[i].rows() != p.nu || p.R[i].cols() != p.nu) bad("R");
        if (p.q[i].size() != p.nz || p.r[i].size() != p.nu) bad("q/r");
        if (p.C[i].rows() != p.ng || p.C[i].cols() != p.nz) bad("C");
        if (p.D[i].rows() != p.ng || p.D[i].cols() != p.nu) bad("D");
        if (p.lg[i].size() != p.ng || p.ug[i].size() != p.ng) bad("lg/ug");
        if (static_cast<int>(p.has_lower[i].size()) != p.ng || static_cast<int>(p.has_upper[i].size()) != p.ng ||
            static_cast<int>(p.soft[i].size()) != p.ng)
            bad("row flags");
        if (p.zl[i].size() != p.ng || p.zu[i].size() != p.ng || p.Zl[i].size() != p.ng || p.Zu[i].size() != p.ng)
            bad("slack penalties");
    }
    if (p.Q_N.rows() != p.nz || p.Q_N.cols() != p.nz || p.q_N.size() != p.nz) bad("terminal block");
    if (p.dz0.size() != p.nz) bad("dz0");
}

GenericQp to_generic(const RefQp& p, Layout& L) {
    const int N = p.N, nz = p.nz, nu = p.nu, ng = p.ng;
    int n = 0;
    L.oz.assign(static_cast<size_t>(N + 1), 0);
    L.ou.assign(static_cast<size_t>(N), 0);
    for (int i = 0; i < N; ++i) {
        L.oz[i] = n; n += nz;
        L.ou[i] = n; n += nu;
    }
    L.oz[N] = n; n += nz;
    L.isl.assign(N, std::vector<int>(ng, -1));
    L.isu = L.isl; L.glo = L.isl; L.gup = L.isl; L.gsl = L.isl; L.gsu = L.isl;
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < ng; ++k)
            if (p.soft[i][k]) {
                if (p.has_lower[i][k]) L.isl[i][k] = n++;
                if (p.has_upper[i][k]) L.isu[i][k] = n++;
            }

    GenericQp g;
    g.n = n;
    g.q = Eigen::VectorXd::Zero(n);
    std::vector<Eigen::Triplet<double>> tp, te, tg;
    auto dense_block = [](std::vector<Eigen::Triplet<double>>& t, int r0, int c0, const Eigen::MatrixXd& M, double sign) {
        for (Eigen::Index r = 0; r < M.rows(); ++r)
            for (Eigen::Index c = 0; c < M.cols(); ++c)
                if (M(r, c) != 0.0) t.emplace_back(r0 + static_cast<int>(r), c0 + static_cast<int>(c), sign * M(r, c));
    };

    // cost
    for (int i = 0; i < N; ++i) {
        dense_block(tp, L.oz[i], L.oz[i], p.Q[i], 1);
        dense_block(tp, L.ou[i], L.oz[i], p.S[i], 1);
        dense_block(tp, L.oz[i], L.ou[i], p.S[i].transpose(), 1);
        dense_block(tp, L.ou[i], L.ou[i], p.R[i], 1);
        g.q.segment(L.oz[i], nz) = p.q[i];
        g.q.segment(L.ou[i], nu) = p.r[i];
        for (int k = 0; k < ng; ++k) {
            if (L.isl[i][k] >= 0) { tp.emplace_back(L.isl[i][k], L.isl[i][k], p.Zl[i](k)); g.q(L.isl[i][k]) = p.zl[i](k); }
            if (L.isu[i][k] >= 0) { tp.emplace_back(L.isu[i][k], L.isu[i][k], p.Zu[i](k)); g.q(L.isu[i][k]) = p.zu[i](k); }
        }
    }
    dense_block(tp, L.oz[N], L.oz[N], p.Q_N, 1);
    g.q.segment(L.oz[N], nz) = p.q_N;

    // equalities: dz_0 = dz0, then the dynamics of each stage
    g.me = nz * (N + 1);
    g.e = Eigen::VectorXd::Zero(g.me);
    for (int j = 0; j < nz; ++j) te.emplace_back(j, L.oz[0] + j, 1.0);
    g.e.head(nz) = p.dz0;
    for (int i = 0; i < N; ++i) {
        const int r0 = nz * (i + 1);
        dense_block(te, r0, L.oz[i], p.A[i], 1);
        dense_block(te, r0, L.ou[i], p.B[i], 1);
        for (int j = 0; j < nz; ++j) te.emplace_back(r0 + j, L.oz[i + 1] + j, -1.0);
        g.e.segment(r0, nz) = -p.b[i];
    }

    // inequalities: sides of the rows, then the slack bounds
    std::vector<double> h;
    int m = 0;
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < ng; ++k)
            for (int side = 0; side < 2; ++side) {
                const bool exists = side == 0 ? p.has_lower[i][k] : p.has_upper[i][k];
                if (!exists) continue;
                const double sg = side == 0 ? 1.0 : -1.0;  // upper side: −(C dz + D du) + su ≥ −ug
                dense_block(tg, m, L.oz[i], p.C[i].row(k), sg);
                dense_block(tg, m, L.ou[i], p.D[i].row(k), sg);
                const int slack = side == 0 ? L.isl[i][k] : L.isu[i][k];
                if (slack >= 0) tg.emplace_back(m, slack, 1.0);
                h.push_back(side == 0 ? p.lg[i](k) : -p.ug[i](k));
                (side == 0 ? L.glo : L.gup)[i][k] = m++;
            }
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < ng; ++k) {
            if (L.isl[i][k] >= 0) { tg.emplace_back(m, L.isl[i][k], 1.0); h.push_back(0.0); L.gsl[i][k] = m++; }
            if (L.isu[i][k] >= 0) { tg.emplace_back(m, L.isu[i][k], 1.0); h.push_back(0.0); L.gsu[i][k] = m++; }
        }
    g.m = m;
    g.h = Eigen::Map<Eigen::VectorXd>(h.data(), m);

    g.P.resize(n, n); g.P.setFromTriplets(tp.begin(), tp.end());
    g.E.resize(g.me, n); g.E.setFromTriplets(te.begin(), te.end());
    g.G.resize(m, n); g.G.setFromTriplets(tg.begin(), tg.end());
    return g;
}

struct GenericSolution {
    Eigen::VectorXd x, y, t, lam;  // primal, equality multipliers, inequality slacks and multipliers
    int iterations = 0;
    bool converged = false;
    double res_dual = 0, res_primal = 0, res_dynamics = 0, mu = 0;
};

// Largest step in (0, 1] keeping v + α·dv ≥ 0.
double max_step(const Eigen::VectorXd& v, const Eigen::VectorXd& dv) {
    double a = 1.0;
    for (Eigen::Index k = 0; k < v.size(); ++k)
        if (dv(k) < 0) a = std::min(a, -v(k) / dv(k));
    return a;
}

// Mehrotra predictor-corrector. Residuals (Lagrangian ½xᵀPx + qᵀx − yᵀ(Ex − e) − λᵀ(Gx − h − t)):
//   r_d = Px + q − Eᵀy − Gᵀλ,  r_e = Ex − e,  r_i = Gx − h − t,  r_c = t∘λ − σμ.
// Eliminating Δt = GΔx + r_i and Δλ = −(r_c + λ∘Δt)/t leaves the symmetric indefinite system
//   [ P + GᵀWG  −Eᵀ ] [Δx]   [ −r_d − Gᵀ((r_c + λ∘r_i)/t) ]
//   [ −E         0  ] [Δy] = [  r_e                       ],   W = diag(λ/t),
// factored once per iteration by UMFPACK and solved for the predictor and the corrector.
GenericSolution solve_generic(const GenericQp& g, double tol, double mu_tol, int max_iter) {
    const int n = g.n, me = g.me, m = g.m;
    GenericSolution s;
    s.x = Eigen::VectorXd::Zero(n);
    s.y = Eigen::VectorXd::Zero(me);
    // Start with unit slacks and multipliers (the constraints are normalised, so 1 is the natural
    // scale); a slack is raised to the constraint's value where that is larger.
    s.t = (g.G * s.x - g.h).cwiseMax(1.0);
    s.lam = Eigen::VectorXd::Ones(m);
    const Eigen::SparseMatrix<double> Gt = g.G.transpose();
    const Eigen::SparseMatrix<double> Et = g.E.transpose();

    Eigen::VectorXd r_d, r_e, r_i;
    auto residuals = [&]() {
        r_d = g.P * s.x + g.q - Et * s.y - Gt * s.lam;
        r_e = g.E * s.x - g.e;
        r_i = g.G * s.x - g.h - s.t;
        s.res_dual = r_d.size() ? r_d.lpNorm<Eigen::Infinity>() : 0.0;
        s.res_dynamics = r_e.size() ? r_e.lpNorm<Eigen::Infinity>() : 0.0;
        s.res_primal = r_i.size() ? r_i.lpNorm<Eigen::Infinity>() : 0.0;
        s.mu = m > 0 ? s.t.dot(s.lam) / m : 0.0;
    };

    Eigen::UmfPackLU<Eigen::SparseMatrix<double>> lu;
    for (int k = 0;; ++k) {
        residuals();
        s.iterations = k;
        if (std::max({s.res_dual, s.res_primal, s.res_dynamics}) <= tol && s.mu <= mu_tol) { s.converged = true; break; }
        if (k == max_iter) break;

        const Eigen::VectorXd w = s.lam.cwiseQuotient(s.t);
        const Eigen::SparseMatrix<double> WG = w.asDiagonal() * g.G;
        const Eigen::SparseMatrix<double> K11 = g.P + Gt * WG;
        std::vector<Eigen::Triplet<double>> tk;
        tk.reserve(static_cast<size_t>(K11.nonZeros() + 2 * g.E.nonZeros()));
        for (int c = 0; c < K11.outerSize(); ++c)
            for (Eigen::SparseMatrix<double>::InnerIterator it(K11, c); it; ++it) tk.emplace_back(it.row(), it.col(), it.value());
        for (int c = 0; c < g.E.outerSize(); ++c)
            for (Eigen::SparseMatrix<double>::InnerIterator it(g.E, c); it; ++it) {
                tk.emplace_back(n + it.row(), it.col(), -it.value());
                tk.emplace_back(it.col(), n + it.row(), -it.value());
            }
        Eigen::SparseMatrix<double> K(n + me, n + me);
        K.setFromTriplets(tk.begin(), tk.end());
        lu.compute(K);
        if (lu.info() != Eigen::Success) break;

        // One Newton direction for a given complementarity residual r_c.
        Eigen::VectorXd dx, dy, dt, dl;
        auto direction = [&](const Eigen::VectorXd& r_c) {
            Eigen::VectorXd rhs(n + me);
            rhs.head(n) = -r_d - Gt * (r_c + s.lam.cwiseProduct(r_i)).cwiseQuotient(s.t);
            rhs.tail(me) = r_e;
            const Eigen::VectorXd sol = lu.solve(rhs);
            dx = sol.head(n);
            dy = sol.tail(me);
            dt = g.G * dx + r_i;
            dl = -(r_c + s.lam.cwiseProduct(dt)).cwiseQuotient(s.t);
            return lu.info() == Eigen::Success && sol.allFinite();
        };

        // predictor (affine scaling)
        if (!direction(s.t.cwiseProduct(s.lam))) break;
        if (m > 0) {
            const double a_aff = std::min(max_step(s.t, dt), max_step(s.lam, dl));
            const double mu_aff = (s.t + a_aff * dt).dot(s.lam + a_aff * dl) / m;
            const double sigma = std::clamp(std::pow(mu_aff / s.mu, 3), 0.0, 1.0);
            // corrector: second-order term of the affine step and centring
            const Eigen::VectorXd r_c = s.t.cwiseProduct(s.lam) + dt.cwiseProduct(dl) - Eigen::VectorXd::Constant(m, sigma * s.mu);
            if (!direction(r_c)) break;
        }
        // One step length for primal and dual (the dual residual couples them through Px), kept off
        // the boundary by the usual fraction 0.995.
        const double a = m > 0 ? std::min(1.0, 0.995 * std::min(max_step(s.t, dt), max_step(s.lam, dl))) : 1.0;
        const GenericSolution previous = s;
        s.x += a * dx;
        s.y += a * dy;
        s.t += a * dt;
        s.lam += a * dl;
        if (!(s.x.allFinite() && s.y.allFinite() && s.t.allFinite() && s.lam.allFinite())) {
            s = previous;  // overflow: keep the last finite iterate, unconverged
            break;
        }
    }
    return s;
}

// Phase 1 for a QP that did not converge: minimise ½ε·xᵀPx + Σ v_k subject to Ex = e, Gx + v ≥ h,
// v ≥ 0. It is always feasible; its Σv is the least total violation (an exact penalty: with ε = 1e-6
// the multipliers stay far below 1, so v = 0 whenever the QP is feasible). The tiny P term keeps the
// Newton systems regular.
GenericQp phase_one(const GenericQp& g) {
    const double eps = 1e-6;
    GenericQp f;
    f.n = g.n + g.m;
    f.me = g.me;
    f.m = 2 * g.m;
    std::vector<Eigen::Triplet<double>> tp, te, tg;
    for (int c = 0; c < g.P.outerSize(); ++c)
        for (Eigen::SparseMatrix<double>::InnerIterator it(g.P, c); it; ++it) tp.emplace_back(it.row(), it.col(), eps * it.value());
    for (int c = 0; c < g.E.outerSize(); ++c)
        for (Eigen::SparseMatrix<double>::InnerIterator it(g.E, c); it; ++it) te.emplace_back(it.row(), it.col(), it.value());
    for (int c = 0; c < g.G.outerSize(); ++c)
        for (Eigen::SparseMatrix<double>::InnerIterator it(g.G, c); it; ++it) tg.emplace_back(it.row(), it.col(), it.value());
    for (int k = 0; k < g.m; ++k) {
        tg.emplace_back(k, g.n + k, 1.0);
        tg.emplace_back(g.m + k, g.n + k, 1.0);
    }
    f.q = Eigen::VectorXd::Zero(f.n);
    f.q.tail(g.m).setOnes();
    f.e = g.e;
    f.h = Eigen::VectorXd::Zero(f.m);
    f.h.head(g.m) = g.h;
    f.P.resize(f.n, f.n); f.P.setFromTriplets(tp.begin(), tp.end());
    f.E.resize(f.me, f.n); f.E.setFromTriplets(te.begin(), te.end());
    f.G.resize(f.m, f.n); f.G.setFromTriplets(tg.begin(), tg.end());
    return f;
}

RefQpSolution from_generic(const RefQp& p, const Layout& L, const Eigen::VectorXd& x, const Eigen::VectorXd& y,
                           const Eigen::VectorXd& lam) {
    RefQpSolution s;
    const int N = p.N;
    for (int i = 0; i <= N; ++i) s.dz.push_back(x.segment(L.oz[i], p.nz));
    for (int i = 0; i < N; ++i) {
        s.du.push_back(x.segment(L.ou[i], p.nu));
        // y multiplies (A dz + B du − dz⁺ + b) with a minus sign in the generic Lagrangian: pi = −y.
        s.pi.push_back(-y.segment(p.nz * (i + 1), p.nz));
        Eigen::VectorXd ll = Eigen::VectorXd::Zero(p.ng), lu = ll, sl = ll, su = ll;
        for (int k = 0; k < p.ng; ++k) {
            if (L.glo[i][k] >= 0) ll(k) = lam(L.glo[i][k]);
            if (L.gup[i][k] >= 0) lu(k) = lam(L.gup[i][k]);
            if (L.isl[i][k] >= 0) sl(k) = x(L.isl[i][k]);
            if (L.isu[i][k] >= 0) su(k) = x(L.isu[i][k]);
        }
        s.lam_lg.push_back(ll); s.lam_ug.push_back(lu);
        s.sl.push_back(sl); s.su.push_back(su);
    }
    return s;
}

}  // namespace

void RefQp::resize(int N_, int nz_, int nu_, int ng_) {
    N = N_; nz = nz_; nu = nu_; ng = ng_;
    const size_t n = static_cast<size_t>(N);
    A.assign(n, Eigen::MatrixXd::Zero(nz, nz));
    B.assign(n, Eigen::MatrixXd::Zero(nz, nu));
    b.assign(n, Eigen::VectorXd::Zero(nz));
    Q.assign(n, Eigen::MatrixXd::Zero(nz, nz));
    S.assign(n, Eigen::MatrixXd::Zero(nu, nz));
    R.assign(n, Eigen::MatrixXd::Zero(nu, nu));
    q.assign(n, Eigen::VectorXd::Zero(nz));
    r.assign(n, Eigen::VectorXd::Zero(nu));
    C.assign(n, Eigen::MatrixXd::Zero(ng, nz));
    D.assign(n, Eigen::MatrixXd::Zero(ng, nu));
    lg.assign(n, Eigen::VectorXd::Zero(ng));
    ug.assign(n, Eigen::VectorXd::Zero(ng));
    has_lower.assign(n, std::vector<bool>(static_cast<size_t>(ng), false));
    has_upper = has_lower;
    soft = has_lower;
    zl.assign(n, Eigen::VectorXd::Zero(ng));
    zu = zl; Zl = zl; Zu = zl;
    Q_N = Eigen::MatrixXd::Zero(nz, nz);
    q_N = Eigen::VectorXd::Zero(nz);
    dz0 = Eigen::VectorXd::Zero(nz);
}

RefQpSolution solve_reference_qp(const RefQp& qp, double tol, int max_iter, double mu_tol) {
    if (!(mu_tol > 0 && mu_tol < tol)) mu_tol = tol;
    check_sizes(qp);
    Layout L;
    const GenericQp g = to_generic(qp, L);
    GenericSolution s = solve_generic(g, tol, mu_tol, std::max(0, max_iter));
    RefQpSolution out;
    if (s.converged) {
        out = from_generic(qp, L, s.x, s.y, s.lam);
        out.status = REF_QP_SUCCESS;
    } else {
        bool infeasible = false;
        GenericSolution f;
        if (g.m > 0) {
            f = solve_generic(phase_one(g), tol, mu_tol, std::max(max_iter, 100));
            const double violation = f.x.tail(g.m).sum();
            infeasible = f.converged && violation > std::max(1e-6, 10 * tol);
        }
        if (infeasible) {
            out = from_generic(qp, L, f.x.head(g.n), f.y, f.lam.head(g.m));
            out.status = REF_QP_INFEASIBLE;
            out.iterations = s.iterations + f.iterations;
            out.res_dual = f.res_dual; out.res_primal = f.res_primal; out.res_dynamics = f.res_dynamics; out.mu = f.mu;
            return out;
        }
        out = from_generic(qp, L, s.x, s.y, s.lam);
        out.status = REF_QP_FAILURE;
        out.iterations = s.iterations + f.iterations;
        out.res_dual = s.res_dual; out.res_primal = s.res_primal; out.res_dynamics = s.res_dynamics; out.mu = s.mu;
        return out;
    }
    out.iterations = s.iterations;
    out.res_dual = s.res_dual; out.res_primal = s.res_primal; out.res_dynamics = s.res_dynamics; out.mu = s.mu;
    return out;
}

double RefQpKkt::max() const { return std::max({stationarity, primal, dual, complementarity}); }

RefQpKkt qp_kkt_residuals(const RefQp& p, const RefQpSolution& s) {
    RefQpKkt k;
    auto upd = [](double& a, double v) { a = std::max(a, std::abs(v)); };
    const int N = p.N;
    upd(k.primal, (s.dz[0] - p.dz0).lpNorm<Eigen::Infinity>());
    for (int i = 0; i <= N; ++i) {
        // ∇ in dz_i (i ≥ 1; dz_0 is fixed by its equality) and du_i (i < N)
        if (i >= 1) {
            Eigen::VectorXd gz = (i < N ? Eigen::VectorXd(p.Q[i] * s.dz[i] + p.S[i].transpose() * s.du[i] + p.q[i] +
                                                          p.A[i].transpose() * s.pi[i] - p.C[i].transpose() * (s.lam_lg[i] - s.lam_ug[i]))
                                        : Eigen::VectorXd(p.Q_N * s.dz[N] + p.q_N)) - s.pi[i - 1];
            if (gz.size()) upd(k.stationarity, gz.lpNorm<Eigen::Infinity>());
        }
        if (i == N) break;
        const Eigen::VectorXd gu = p.S[i] * s.dz[i] + p.R[i] * s.du[i] + p.r[i] + p.B[i].transpose() * s.pi[i] -
                                   p.D[i].transpose() * (s.lam_lg[i] - s.lam_ug[i]);
        if (gu.size()) upd(k.stationarity, gu.lpNorm<Eigen::Infinity>());
        const Eigen::VectorXd def = p.A[i] * s.dz[i] + p.B[i] * s.du[i] + p.b[i] - s.dz[i + 1];
        if (def.size()) upd(k.primal, def.lpNorm<Eigen::Infinity>());
        const Eigen::VectorXd v = p.C[i] * s.dz[i] + p.D[i] * s.du[i];
        for (int j = 0; j < p.ng; ++j) {
            const bool soft = p.soft[i][j];
            for (int side = 0; side < 2; ++side) {
                if (!(side == 0 ? p.has_lower[i][j] : p.has_upper[i][j])) continue;
                const double slack = soft ? (side == 0 ? s.sl[i](j) : s.su[i](j)) : 0.0;
                const double margin = side == 0 ? v(j) + slack - p.lg[i](j) : p.ug[i](j) - v(j) + slack;
                const double lam = side == 0 ? s.lam_lg[i](j) : s.lam_ug[i](j);
                k.primal = std::max(k.primal, -margin);
                k.dual = std::max(k.dual, -lam);
                upd(k.complementarity, lam * margin);
                if (soft) {
                    // multiplier of slack ≥ 0 from stationarity in the slack: z + Z·s − λ − ν = 0
                    const double nu = side == 0 ? p.zl[i](j) + p.Zl[i](j) * slack - lam : p.zu[i](j) + p.Zu[i](j) * slack - lam;
                    k.primal = std::max(k.primal, -slack);
                    k.dual = std::max(k.dual, -nu);
                    upd(k.complementarity, nu * slack);
                }
            }
        }
    }
    return k;
}

double qp_objective(const RefQp& p, const RefQpSolution& s) {
    double f = qp_model_decrease(p, s);
    for (int i = 0; i < p.N; ++i)
        for (int j = 0; j < p.ng; ++j) {
            if (!p.soft[i][j]) continue;
            if (p.has_lower[i][j]) f += p.zl[i](j) * s.sl[i](j) + 0.5 * p.Zl[i](j) * s.sl[i](j) * s.sl[i](j);
            if (p.has_upper[i][j]) f += p.zu[i](j) * s.su[i](j) + 0.5 * p.Zu[i](j) * s.su[i](j) * s.su[i](j);
        }
    return f;
}

double qp_hessian_step_norm(const RefQp& p, const RefQpSolution& s) {
    double worst = 0;
    for (int i = 0; i < p.N; ++i) {
        const Eigen::VectorXd hz = p.Q[i] * s.dz[i] + p.S[i].transpose() * s.du[i];
        const Eigen::VectorXd hu = p.S[i] * s.dz[i] + p.R[i] * s.du[i];
        if (hz.size()) worst = std::max(worst, hz.lpNorm<Eigen::Infinity>());
        if (hu.size()) worst = std::max(worst, hu.lpNorm<Eigen::Infinity>());
    }
    const Eigen::VectorXd hN = p.Q_N * s.dz[p.N];
    if (hN.size()) worst = std::max(worst, hN.lpNorm<Eigen::Infinity>());
    return worst;
}

double qp_model_decrease(const RefQp& p, const RefQpSolution& s) {
    double f = 0;
    for (int i = 0; i < p.N; ++i) {
        f += 0.5 * s.dz[i].dot(p.Q[i] * s.dz[i]) + s.du[i].dot(p.S[i] * s.dz[i]) + 0.5 * s.du[i].dot(p.R[i] * s.du[i]);
        f += p.q[i].dot(s.dz[i]) + p.r[i].dot(s.du[i]);
    }
    f += 0.5 * s.dz[p.N].dot(p.Q_N * s.dz[p.N]) + p.q_N.dot(s.dz[p.N]);
    return f;
}

// ===================================================================================================
// The NMPC

const char* to_string(RefStatus s) {
    switch (s) {
        case RefStatus::Success: return "SUCCESS";
        case RefStatus::NanDetected: return "NAN_DETECTED";
        case RefStatus::MaxIter: return "MAXITER";
        case RefStatus::MinStep: return "MINSTEP";
        case RefStatus::QpFailure: return "QP_FAILURE";
        case RefStatus::Ready: return "READY";
        case RefStatus::Infeasible: return "INFEASIBLE";
    }
    return "?";
}

ReferenceSolver::ReferenceSolver(const Spec& s) : spec_(s), model_(s) {
    if (!s.mpc) throw std::invalid_argument("ReferenceSolver: the spec has no mpc part");
    const Mpc& mpc = *s.mpc;
    if (mpc.horizon < 1) throw std::invalid_argument("ReferenceSolver: mpc.horizon must be >= 1");
    options = mpc.solver;
    N_ = mpc.horizon;
    nx_ = model_.nx();
    nu_ = model_.nu();
    ny_ = model_.ny();
    std::vector<bool> fed_back(static_cast<size_t>(ny_), false);
    for (const NetworkInput& ni : s.network_inputs)
        if (ni.source == NetworkInput::Source::Output) fed_back[static_cast<size_t>(ni.index)] = true;
    fb_pos_.assign(static_cast<size_t>(ny_), -1);
    for (int o = 0; o < ny_; ++o)
        if (fed_back[o]) { fb_pos_[o] = static_cast<int>(fb_.size()); fb_.push_back(o); }
    nf_ = static_cast<int>(fb_.size());
    nz_ = nx_ + nf_ + nu_;

    // s_y: the output scaling; s_u[j]: the input scaling at the first network input fed by input j
    s_y_ = Eigen::Map<const Eigen::VectorXd>(s.output_scaling.scale.data(), ny_);
    s_u_ = Eigen::VectorXd::Ones(nu_);
    std::vector<bool> seen(static_cast<size_t>(nu_), false);
    for (size_t i = 0; i < s.network_inputs.size(); ++i) {
        const NetworkInput& ni = s.network_inputs[i];
        if (ni.source == NetworkInput::Source::Input && !seen[ni.index]) {
            seen[ni.index] = true;
            s_u_(ni.index) = s.input_scaling.scale[i];
        }
    }

    w_y_ = Eigen::VectorXd::Zero(ny_); w_u_ = Eigen::VectorXd::Zero(nu_); w_du_ = Eigen::VectorXd::Zero(nu_);
    uref_ = Eigen::VectorXd::Zero(nu_);
    u_lo_ = Eigen::VectorXd::Constant(nu_, -kInf); u_hi_ = Eigen::VectorXd::Constant(nu_, kInf);
    du_lo_ = u_lo_; du_hi_ = u_hi_;
    y_lo_ = Eigen::VectorXd::Constant(ny_, -kInf); y_hi_ = Eigen::VectorXd::Constant(ny_, kInf);
    zl_ = Eigen::VectorXd::Zero(ny_); zu_ = zl_; Zl_ = zl_; Zu_ = zl_;
    yref_ = Eigen::MatrixXd::Zero(N_ + 1, ny_);
    terminal_weight_ = mpc.terminal_weight;
    std::vector<const MpcOutput*> out_by_index(static_cast<size_t>(ny_), nullptr);
    for (const MpcOutput& o : mpc.outputs) {
        out_by_index[static_cast<size_t>(o.index)] = &o;
        w_y_(o.index) = o.weight;
        for (int i = 0; i <= N_; ++i)
            if (!o.reference.empty())
                yref_(i, o.index) = o.reference.size() == 1 ? o.reference[0] : o.reference[std::min<size_t>(i, o.reference.size() - 1)];
        if (o.lower) y_lo_(o.index) = *o.lower;
        if (o.upper) y_hi_(o.index) = *o.upper;
        zl_(o.index) = o.zl; zu_(o.index) = o.zu; Zl_(o.index) = o.Zl; Zu_(o.index) = o.Zu;
    }
    std::vector<const MpcInput*> in_by_index(static_cast<size_t>(nu_), nullptr);
    for (const MpcInput& u : mpc.inputs) {
        in_by_index[static_cast<size_t>(u.index)] = &u;
        w_u_(u.index) = u.weight;
        w_du_(u.index) = u.rate_weight;
        uref_(u.index) = u.reference;
        u_lo_(u.index) = u.lower;
        u_hi_(u.index) = u.upper;
        if (u.rate_lower) du_lo_(u.index) = *u.rate_lower;
        if (u.rate_upper) du_hi_(u.index) = *u.rate_upper;
    }
    for (int j = 0; j < nu_; ++j) {
        if (!in_by_index[j]) throw std::invalid_argument("ReferenceSolver: input " + std::to_string(j) + " has no mpc entry");
        rows_.push_back({Row::Kind::Input, j, true, true, false});
    }
    for (int j = 0; j < nu_; ++j) {
        const MpcInput* u = in_by_index[j];
        if (u->rate_lower || u->rate_upper) rows_.push_back({Row::Kind::Rate, j, u->rate_lower.has_value(), u->rate_upper.has_value(), false});
    }
    for (int o = 0; o < ny_; ++o) {
        const MpcOutput* mo = out_by_index[o];
        if (mo && (mo->lower || mo->upper)) rows_.push_back({Row::Kind::Output, o, mo->lower.has_value(), mo->upper.has_value(), mo->soft});
    }
    z0_ = Eigen::VectorXd::Zero(nz_);
}

// ---- run-time data ----

void ReferenceSolver::set_initial_state(const Eigen::VectorXd& x, const Eigen::VectorXd& y_prev, const Eigen::VectorXd& u_prev) {
    if (x.size() != nx_ || y_prev.size() != ny_ || u_prev.size() != nu_)
        throw std::invalid_argument("set_initial_state: expected x of " + std::to_string(nx_) + ", y_prev of " +
                                    std::to_string(ny_) + ", u_prev of " + std::to_string(nu_));
    Eigen::VectorXd z(nz_);
    z.head(nx_) = x;
    for (int j = 0; j < nf_; ++j) z(nx_ + j) = y_prev(fb_[j]);
    z.tail(nu_) = u_prev;
    set_initial_z(z);
}

void ReferenceSolver::set_initial_z(const Eigen::VectorXd& z0) {
    if (z0.size() != nz_) throw std::invalid_argument("set_initial_z: expected " + std::to_string(nz_) + " entries");
    z0_ = z0;
    have_z0_ = true;
}

void ReferenceSolver::set_reference(int stage, const Eigen::VectorXd& y_ref) {
    if (stage < 0 || stage > N_) throw std::invalid_argument("set_reference: stage out of 0..N");
    if (y_ref.size() != ny_) throw std::invalid_argument("set_reference: expected NY entries");
    yref_.row(stage) = y_ref.transpose();
}

void ReferenceSolver::set_reference_all(const Eigen::VectorXd& y_ref) {
    for (int i = 0; i <= N_; ++i) set_reference(i, y_ref);
}

namespace {
void check_index(int k, int n, const char* what) {
    if (k < 0 || k >= n) throw std::invalid_argument(std::string(what) + ": index out of range");
}
void check_weight(double w, const char* what) {
    if (!(w >= 0) || !std::isfinite(w)) throw std::invalid_argument(std::string(what) + ": a weight must be finite and >= 0");
}
}  // namespace

void ReferenceSolver::set_input_reference(int j, double u_ref) { check_index(j, nu_, "set_input_reference"); uref_(j) = u_ref; }
void ReferenceSolver::set_output_weight(int o, double w) { check_index(o, ny_, "set_output_weight"); check_weight(w, "set_output_weight"); w_y_(o) = w; }
void ReferenceSolver::set_input_weight(int j, double w) { check_index(j, nu_, "set_input_weight"); check_weight(w, "set_input_weight"); w_u_(j) = w; }
void ReferenceSolver::set_rate_weight(int j, double w) { check_index(j, nu_, "set_rate_weight"); check_weight(w, "set_rate_weight"); w_du_(j) = w; }
void ReferenceSolver::set_terminal_weight(double w) { check_weight(w, "set_terminal_weight"); terminal_weight_ = w; }

void ReferenceSolver::set_soft_penalties(int o, double zl, double zu, double Zl, double Zu) {
    check_index(o, ny_, "set_soft_penalties");
    for (double w : {zl, zu, Zl, Zu}) check_weight(w, "set_soft_penalties");
    zl_(o) = zl; zu_(o) = zu; Zl_(o) = Zl; Zu_(o) = Zu;
}

void ReferenceSolver::set_input_bounds(int j, double lower, double upper) {
    check_index(j, nu_, "set_input_bounds");
    if (!(lower <= upper)) throw std::invalid_argument("set_input_bounds: lower > upper");
    u_lo_(j) = lower; u_hi_(j) = upper;
}

void ReferenceSolver::set_rate_bounds(int j, double lower, double upper) {
    check_index(j, nu_, "set_rate_bounds");
    for (const Row& r : rows_)
        if (r.kind == Row::Kind::Rate && r.index == j) {
            if (r.has_lower) du_lo_(j) = lower;
            if (r.has_upper) du_hi_(j) = upper;
            return;
        }
    throw std::invalid_argument("set_rate_bounds: input " + std::to_string(j) + " has no rate row");
}

void ReferenceSolver::set_output_bounds(int o, double lower, double upper) {
    check_index(o, ny_, "set_output_bounds");
    for (const Row& r : rows_)
        if (r.kind == Row::Kind::Output && r.index == o) {
            if (r.has_lower) y_lo_(o) = lower;
            if (r.has_upper) y_hi_(o) = upper;
            return;
        }
    throw std::invalid_argument("set_output_bounds: output " + std::to_string(o) + " has no constraint row");
}

void ReferenceSolver::adopt_plan(const Eigen::MatrixXd& u) {
    if (u.rows() != N_ || u.cols() != nu_) throw std::invalid_argument("adopt_plan: expected an N x NU plan");
    require_z0();
    RefResult res;
    finish(res, u, z0_);
}

void ReferenceSolver::reset() {
    have_plan_ = false;
    prepared_ = false;
}

void ReferenceSolver::require_z0() const {
    if (!have_z0_) throw std::logic_error("ReferenceSolver: set_initial_state before solving");
}

// ---- model, residuals, rows ----

ReferenceSolver::StageEval ReferenceSolver::eval_stage(const Eigen::VectorXd& z, const Eigen::VectorXd& du, bool jacobians) const {
    StageEval ev;
    const int nv = model_.nv();
    if (!jacobians) {
        const Eigen::VectorXd u = up_of(z) + du;
        Eigen::VectorXd v(nv), xn, y;
        for (int i = 0; i < nv; ++i) {
            const NetworkInput& ni = spec_.network_inputs[static_cast<size_t>(i)];
            v(i) = ni.source == NetworkInput::Source::Input ? u(ni.index) : z(nx_ + fb_pos_[ni.index]);
        }
        model_.step<double>(z.head(nx_), v, xn, y);
        ev.z_next.resize(nz_);
        ev.z_next << xn, y(fb_), u;
        ev.y = y;
        return ev;
    }
    // Forward-mode AutoDiff with one direction per entry of (z, Δu).
    using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;
    const int n = nz_ + nu_;
    VecX<AD> za(nz_), dua(nu_);
    for (int k = 0; k < nz_; ++k) za(k) = AD(z(k), n, k);
    for (int k = 0; k < nu_; ++k) dua(k) = AD(du(k), n, nz_ + k);
    VecX<AD> u(nu_);
    for (int j = 0; j < nu_; ++j) u(j) = za(nx_ + nf_ + j) + dua(j);
    VecX<AD> v(nv), xa = za.head(nx_), xn, y;
    for (int i = 0; i < nv; ++i) {
        const NetworkInput& ni = spec_.network_inputs[static_cast<size_t>(i)];
        v(i) = ni.source == NetworkInput::Source::Input ? u(ni.index) : za(nx_ + fb_pos_[ni.index]);
    }
    model_.step<AD>(xa, v, xn, y);
    auto value_and_grad = [&](const AD& a, double& val, Eigen::RowVectorXd& g) {
        val = a.value();
        g = a.derivatives().size() ? Eigen::RowVectorXd(a.derivatives().transpose()) : Eigen::RowVectorXd::Zero(n);
    };
    Eigen::MatrixXd Jz(nz_, n), Jy(ny_, n);
    ev.z_next.resize(nz_);
    ev.y.resize(ny_);
    Eigen::RowVectorXd g;
    double val;
    for (int k = 0; k < nx_; ++k) { value_and_grad(xn(k), val, g); ev.z_next(k) = val; Jz.row(k) = g; }
    for (int o = 0; o < ny_; ++o) { value_and_grad(y(o), val, g); ev.y(o) = val; Jy.row(o) = g; }
    for (int j = 0; j < nf_; ++j) { ev.z_next(nx_ + j) = ev.y(fb_[j]); Jz.row(nx_ + j) = Jy.row(fb_[j]); }
    for (int j = 0; j < nu_; ++j) { value_and_grad(u(j), val, g); ev.z_next(nx_ + nf_ + j) = val; Jz.row(nx_ + nf_ + j) = g; }
    ev.Fz = Jz.leftCols(nz_); ev.Fu = Jz.rightCols(nu_);
    ev.Yz = Jy.leftCols(nz_); ev.Yu = Jy.rightCols(nu_);
    return ev;
}

void ReferenceSolver::simulate(const Eigen::VectorXd& z0, const Eigen::MatrixXd& dU, Eigen::MatrixXd& Z, Eigen::MatrixXd& Y) const {
    Z.resize(N_ + 1, nz_);
    Y.resize(N_, ny_);
    Z.row(0) = z0.transpose();
    for (int i = 0; i < N_; ++i) {
        const StageEval ev = eval_stage(Z.row(i).transpose(), dU.row(i).transpose(), false);
        Z.row(i + 1) = ev.z_next.transpose();
        Y.row(i) = ev.y.transpose();
    }
}

Eigen::VectorXd ReferenceSolver::residual(int stage, const Eigen::VectorXd& z, const Eigen::VectorXd& du,
                                          const StageEval& ev, Eigen::MatrixXd* jac) const {
    const int n = nz_ + nu_;
    std::vector<double> r;
    std::vector<Eigen::RowVectorXd> J;
    const bool terminal = stage == N_;
    const double ow = terminal ? terminal_weight_ : 1.0;
    for (int o = 0; o < ny_; ++o) {
        const double w = ow * w_y_(o);
        if (!(w > 0)) continue;
        const double c = std::sqrt(w) / s_y_(o);
        r.push_back(c * (ev.y(o) - yref_(stage, o)));
        if (jac) {
            Eigen::RowVectorXd row(n);
            row << c * ev.Yz.row(o), c * ev.Yu.row(o);
            J.push_back(row);
        }
    }
    if (!terminal) {
        for (int j = 0; j < nu_; ++j) {
            if (!(w_u_(j) > 0)) continue;
            const double c = std::sqrt(w_u_(j)) / s_u_(j);
            r.push_back(c * (z(nx_ + nf_ + j) + du(j) - uref_(j)));
            if (jac) {
                Eigen::RowVectorXd row = Eigen::RowVectorXd::Zero(n);
                row(nx_ + nf_ + j) = c;
                row(nz_ + j) = c;
                J.push_back(row);
            }
        }
        for (int j = 0; j < nu_; ++j) {
            if (!(w_du_(j) > 0)) continue;
            const double c = std::sqrt(w_du_(j)) / s_u_(j);
            r.push_back(c * du(j));
            if (jac) {
                Eigen::RowVectorXd row = Eigen::RowVectorXd::Zero(n);
                row(nz_ + j) = c;
                J.push_back(row);
            }
        }
    }
    if (jac) {
        jac->resize(static_cast<Eigen::Index>(J.size()), n);
        for (size_t k = 0; k < J.size(); ++k) jac->row(static_cast<Eigen::Index>(k)) = J[k];
    }
    return Eigen::Map<Eigen::VectorXd>(r.data(), static_cast<Eigen::Index>(r.size()));
}

Eigen::VectorXd ReferenceSolver::row_values(const Eigen::VectorXd& z, const Eigen::VectorXd& du, const Eigen::VectorXd& y) const {
    Eigen::VectorXd h(ng());
    for (int k = 0; k < ng(); ++k) {
        const Row& r = rows_[k];
        switch (r.kind) {
            case Row::Kind::Input: h(k) = (z(nx_ + nf_ + r.index) + du(r.index)) / s_u_(r.index); break;
            case Row::Kind::Rate: h(k) = du(r.index) / s_u_(r.index); break;
            case Row::Kind::Output: h(k) = y(r.index) / s_y_(r.index); break;
        }
    }
    return h;
}

Eigen::VectorXd ReferenceSolver::row_lower() const {
    Eigen::VectorXd l(ng());
    for (int k = 0; k < ng(); ++k) {
        const Row& r = rows_[k];
        if (!r.has_lower) { l(k) = -kInf; continue; }
        switch (r.kind) {
            case Row::Kind::Input: l(k) = u_lo_(r.index) / s_u_(r.index); break;
            case Row::Kind::Rate: l(k) = du_lo_(r.index) / s_u_(r.index); break;
            case Row::Kind::Output: l(k) = y_lo_(r.index) / s_y_(r.index); break;
        }
    }
    return l;
}

Eigen::VectorXd ReferenceSolver::row_upper() const {
    Eigen::VectorXd u(ng());
    for (int k = 0; k < ng(); ++k) {
        const Row& r = rows_[k];
        if (!r.has_upper) { u(k) = kInf; continue; }
        switch (r.kind) {
            case Row::Kind::Input: u(k) = u_hi_(r.index) / s_u_(r.index); break;
            case Row::Kind::Rate: u(k) = du_hi_(r.index) / s_u_(r.index); break;
            case Row::Kind::Output: u(k) = y_hi_(r.index) / s_y_(r.index); break;
        }
    }
    return u;
}

RefQp ReferenceSolver::build_qp(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z, const Eigen::VectorXd& dz0) const {
    if (dU.rows() != N_ || dU.cols() != nu_ || Z.rows() != N_ + 1 || Z.cols() != nz_)
        throw std::invalid_argument("build_qp: expected dU N x NU and Z (N+1) x NZ");
    RefQp qp;
    qp.resize(N_, nz_, nu_, ng());
    if (dz0.size()) {
        if (dz0.size() != nz_) throw std::invalid_argument("build_qp: dz0 must have NZ entries");
        qp.dz0 = dz0;
    }
    const double rho = options.regularization;
    const Eigen::VectorXd lo = row_lower(), hi = row_upper();
    const int n = nz_ + nu_;
    for (int i = 0; i < N_; ++i) {
        const Eigen::VectorXd z = Z.row(i).transpose(), du = dU.row(i).transpose();
        const StageEval ev = eval_stage(z, du, true);
        qp.A[i] = ev.Fz;
        qp.B[i] = ev.Fu;
        qp.b[i] = ev.z_next - Z.row(i + 1).transpose();
        // Gauss-Newton: H = 2 JᵀJ + ρI, g = 2 Jᵀr (J has no ½, so neither has its model)
        Eigen::MatrixXd J;
        const Eigen::VectorXd r = residual(i, z, du, ev, &J);
        const Eigen::MatrixXd H = 2.0 * J.transpose() * J + rho * Eigen::MatrixXd::Identity(n, n);
        const Eigen::VectorXd g = 2.0 * J.transpose() * r;
        qp.Q[i] = H.topLeftCorner(nz_, nz_);
        qp.S[i] = H.bottomLeftCorner(nu_, nz_);
        qp.R[i] = H.bottomRightCorner(nu_, nu_);
        qp.q[i] = g.head(nz_);
        qp.r[i] = g.tail(nu_);
        // rows: values, Jacobians, bounds minus values
        const Eigen::VectorXd h = row_values(z, du, ev.y);
        for (int k = 0; k < ng(); ++k) {
            const Row& row = rows_[k];
            switch (row.kind) {
                case Row::Kind::Input:
                    qp.C[i](k, nx_ + nf_ + row.index) = 1.0 / s_u_(row.index);
                    qp.D[i](k, row.index) = 1.0 / s_u_(row.index);
                    break;
                case Row::Kind::Rate:
                    qp.D[i](k, row.index) = 1.0 / s_u_(row.index);
                    break;
                case Row::Kind::Output:
                    qp.C[i].row(k) = ev.Yz.row(row.index) / s_y_(row.index);
                    qp.D[i].row(k) = ev.Yu.row(row.index) / s_y_(row.index);
                    break;
            }
            qp.has_lower[i][k] = row.has_lower;
            qp.has_upper[i][k] = row.has_upper;
            qp.soft[i][k] = row.soft;
            if (row.has_lower) qp.lg[i](k) = lo(k) - h(k);
            if (row.has_upper) qp.ug[i](k) = hi(k) - h(k);
            if (row.soft) {
                qp.zl[i](k) = zl_(row.index); qp.zu[i](k) = zu_(row.index);
                qp.Zl[i](k) = Zl_(row.index); qp.Zu[i](k) = Zu_(row.index);
            }
        }
    }
    // terminal: y_N = g(z_N, Δu = 0); with terminal_weight 0 only the regularisation remains
    const Eigen::VectorXd zN = Z.row(N_).transpose();
    qp.Q_N = rho * Eigen::MatrixXd::Identity(nz_, nz_);
    if (terminal_weight_ > 0) {
        const StageEval ev = eval_stage(zN, Eigen::VectorXd::Zero(nu_), true);
        Eigen::MatrixXd J;
        const Eigen::VectorXd r = residual(N_, zN, Eigen::VectorXd::Zero(nu_), ev, &J);
        const Eigen::MatrixXd Jz = J.leftCols(nz_);
        qp.Q_N += 2.0 * Jz.transpose() * Jz;
        qp.q_N = 2.0 * Jz.transpose() * r;
    }
    return qp;
}

double ReferenceSolver::cost(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const {
    double J = 0;
    for (int i = 0; i < N_; ++i) {
        const Eigen::VectorXd z = Z.row(i).transpose(), du = dU.row(i).transpose();
        J += residual(i, z, du, eval_stage(z, du, false), nullptr).squaredNorm();
    }
    if (terminal_weight_ > 0) {
        const Eigen::VectorXd zN = Z.row(N_).transpose(), zero = Eigen::VectorXd::Zero(nu_);
        J += residual(N_, zN, zero, eval_stage(zN, zero, false), nullptr).squaredNorm();
    }
    return J;
}

double ReferenceSolver::soft_penalty(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const {
    const Eigen::VectorXd lo = row_lower(), hi = row_upper();
    double p = 0;
    for (int i = 0; i < N_; ++i) {
        const Eigen::VectorXd z = Z.row(i).transpose(), du = dU.row(i).transpose();
        const Eigen::VectorXd h = row_values(z, du, eval_stage(z, du, false).y);
        for (int k = 0; k < ng(); ++k) {
            const Row& r = rows_[k];
            if (!r.soft) continue;
            const double vl = r.has_lower ? std::max(0.0, lo(k) - h(k)) : 0.0;
            const double vu = r.has_upper ? std::max(0.0, h(k) - hi(k)) : 0.0;
            p += zl_(r.index) * vl + 0.5 * Zl_(r.index) * vl * vl + zu_(r.index) * vu + 0.5 * Zu_(r.index) * vu * vu;
        }
    }
    return p;
}

double ReferenceSolver::hard_output_violation(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const {
    const Eigen::VectorXd lo = row_lower(), hi = row_upper();
    double v = 0;
    for (int i = 0; i < N_; ++i) {
        const Eigen::VectorXd z = Z.row(i).transpose(), du = dU.row(i).transpose();
        const Eigen::VectorXd h = row_values(z, du, eval_stage(z, du, false).y);
        for (int k = 0; k < ng(); ++k) {
            const Row& r = rows_[k];
            if (r.kind != Row::Kind::Output || r.soft) continue;
            if (r.has_lower) v += std::max(0.0, lo(k) - h(k));
            if (r.has_upper) v += std::max(0.0, h(k) - hi(k));
        }
    }
    return v;
}

double ReferenceSolver::max_hard_violation(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const {
    const Eigen::VectorXd lo = row_lower(), hi = row_upper();
    double v = 0;
    for (int i = 0; i < N_; ++i) {
        const Eigen::VectorXd z = Z.row(i).transpose(), du = dU.row(i).transpose();
        const Eigen::VectorXd h = row_values(z, du, eval_stage(z, du, false).y);
        for (int k = 0; k < ng(); ++k) {
            if (rows_[k].soft) continue;
            if (rows_[k].has_lower) v = std::max(v, lo(k) - h(k));
            if (rows_[k].has_upper) v = std::max(v, h(k) - hi(k));
        }
    }
    return v;
}

double ReferenceSolver::max_defect(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const {
    double d = 0;
    for (int i = 0; i < N_; ++i) {
        const Eigen::VectorXd zn = eval_stage(Z.row(i).transpose(), dU.row(i).transpose(), false).z_next;
        d = std::max(d, (zn - Z.row(i + 1).transpose()).lpNorm<Eigen::Infinity>());
    }
    return d;
}

double ReferenceSolver::merit(const Eigen::MatrixXd& dU, double mu_h) const {
    Eigen::MatrixXd Z, Y;
    simulate(z0_, dU, Z, Y);
    return cost(dU, Z) + soft_penalty(dU, Z) + mu_h * hard_output_violation(dU, Z);
}

double ReferenceSolver::predicted_merit_decrease(const RefQp& qp, const RefQpSolution& sol, double mu_h) const {
    // penalty of output row k in φ at the margins cl = value − lower, cu = upper − value
    auto penalty = [&](int k, double cl, double cu) {
        const Row& r = rows_[k];
        const double vl = r.has_lower ? std::max(0.0, -cl) : 0.0, vu = r.has_upper ? std::max(0.0, -cu) : 0.0;
        if (r.soft) return zl_(r.index) * vl + 0.5 * Zl_(r.index) * vl * vl + zu_(r.index) * vu + 0.5 * Zu_(r.index) * vu * vu;
        return mu_h * (vl + vu);
    };
    double pred = -qp_model_decrease(qp, sol);
    for (int i = 0; i < N_; ++i)
        for (int k = 0; k < ng(); ++k) {
            if (rows_[k].kind != Row::Kind::Output) continue;
            const double d = qp.C[i].row(k).dot(sol.dz[i]) + qp.D[i].row(k).dot(sol.du[i]);
            pred += penalty(k, -qp.lg[i](k), qp.ug[i](k)) - penalty(k, d - qp.lg[i](k), qp.ug[i](k) - d);
        }
    return pred;
}

double ReferenceSolver::merit_resolution(double phi0) const {
    const double eps = spec_.precision == Precision::Float ? static_cast<double>(std::numeric_limits<float>::epsilon())
                                                           : std::numeric_limits<double>::epsilon();
    return 1000 * eps * phi0;
}

// ---- plans ----

Eigen::MatrixXd ReferenceSolver::plan_to_du(const Eigen::MatrixXd& plan, const Eigen::VectorXd& u_prev) const {
    Eigen::MatrixXd dU(N_, nu_);
    for (int i = 0; i < N_; ++i) dU.row(i) = plan.row(i) - (i == 0 ? Eigen::RowVectorXd(u_prev.transpose()) : Eigen::RowVectorXd(plan.row(i - 1)));
    return dU;
}

Eigen::MatrixXd ReferenceSolver::du_to_plan(const Eigen::MatrixXd& dU, const Eigen::VectorXd& u_prev) const {
    Eigen::MatrixXd plan(N_, nu_);
    Eigen::RowVectorXd u = u_prev.transpose();
    for (int i = 0; i < N_; ++i) { u += dU.row(i); plan.row(i) = u; }
    return plan;
}

Eigen::MatrixXd ReferenceSolver::clamp_plan(const Eigen::MatrixXd& plan, const Eigen::VectorXd& u_prev) const {
    Eigen::MatrixXd out = plan;
    for (int i = 0; i < N_; ++i)
        for (int j = 0; j < nu_; ++j) {
            const double prev = i == 0 ? u_prev(j) : out(i - 1, j);
            double u = out(i, j);
            if (!std::isfinite(u)) u = std::isfinite(prev) ? prev : 0.5 * (u_lo_(j) + u_hi_(j));
            if (std::isfinite(prev)) u = std::clamp(u, prev + du_lo_(j), prev + du_hi_(j));
            out(i, j) = std::clamp(u, u_lo_(j), u_hi_(j));
        }
    return out;
}

Eigen::MatrixXd ReferenceSolver::shift_plan(const Eigen::MatrixXd& plan) const {
    Eigen::MatrixXd s(N_, nu_);
    for (int i = 0; i < N_; ++i) s.row(i) = plan.row(std::min(i + 1, N_ - 1));
    return s;
}

// First solve: hold u_prev; later: the previous plan shifted (clamping is the caller's business, so the
// first solve starts exactly at the held input as formulation.md says).
Eigen::MatrixXd ReferenceSolver::start_plan(const Eigen::VectorXd& u_prev) const {
    if (!have_plan_) return u_prev.transpose().replicate(N_, 1);
    return clamp_plan(shift_plan(plan_), u_prev);
}

// The returned plan: clamped to the hardware bounds (a no-op up to the QP tolerance, since input rows
// are linear and hard), then re-simulated from z_0. It becomes the plan the next solve shifts.
void ReferenceSolver::finish(RefResult& res, const Eigen::MatrixXd& plan_in, const Eigen::VectorXd& z0) {
    Eigen::MatrixXd plan = plan_in;
    for (int i = 0; i < N_; ++i)
        for (int j = 0; j < nu_; ++j) plan(i, j) = std::clamp(plan(i, j), u_lo_(j), u_hi_(j));
    res.u = plan;
    res.du = plan_to_du(plan, up_of(z0));
    simulate(z0, res.du, res.z, res.y);
    res.cost = cost(res.du, res.z) + soft_penalty(res.du, res.z);
    res.sqp_iterations = static_cast<int>(res.iterations.size());
    plan_ = plan;
    plan_z_ = res.z;
    have_plan_ = true;
}

// Safety: the plan the solve started from (the shifted previous plan, or u_prev held), clamped to the
// input and rate bounds. Its controls are finite even when z_0 is not (then only z and y are NaN).
void ReferenceSolver::fallback(RefResult& res, RefStatus status, const Eigen::VectorXd& z0) {
    res.status = status;
    res.max_defect = 0;
    finish(res, clamp_plan(res.u_start, up_of(z0)), z0);
}

// ---- SQP ----

RefResult ReferenceSolver::solve() {
    if (options.mode == SolverOptions::Mode::Rti) {
        prepare();
        return feedback();
    }
    require_z0();
    RefResult res;
    const Eigen::VectorXd z0 = z0_;
    const Eigen::VectorXd u_prev = up_of(z0);
    res.u_start = start_plan(u_prev);
    if (!z0.allFinite()) { fallback(res, RefStatus::NanDetected, z0); return res; }

    Eigen::MatrixXd dU = plan_to_du(res.u_start, u_prev), Z, Y;
    simulate(z0, dU, Z, Y);
    const bool merit_mode = options.globalization == SolverOptions::Globalization::MeritBacktracking;
    double mu_h = 0;
    RefStatus status = RefStatus::MaxIter;
    for (int k = 0; k < options.max_sqp_iterations; ++k) {
        if (!finite(Z) || !finite(dU)) { fallback(res, RefStatus::NanDetected, z0); return res; }
        RefIteration it;
        it.dU = dU;
        it.Z = Z;
        it.qp = build_qp(dU, Z);
        if (!qp_finite(it.qp)) { fallback(res, RefStatus::NanDetected, z0); return res; }
        it.qp_solution = solve_reference_qp(it.qp, options.qp_tolerance, options.qp_max_iterations, options.qp_complementarity_tolerance);
        res.qp_iterations += it.qp_solution.iterations;
        const RefQpSolution& d = it.qp_solution;
        bool nan = false;
        for (int i = 0; i <= N_; ++i) nan |= !d.dz[i].allFinite() || (i < N_ && !d.du[i].allFinite());
        it.stationarity = qp_hessian_step_norm(it.qp, d);
        it.constraint_residual = max_hard_violation(dU, Z) + max_defect(dU, Z);
        it.dU_after = dU;
        it.Z_after = Z;
        res.iterations.push_back(it);
        res.stationarity = it.stationarity;
        res.constraint_residual = it.constraint_residual;
        if (nan || !std::isfinite(it.stationarity)) { fallback(res, RefStatus::NanDetected, z0); return res; }
        if (d.status == REF_QP_INFEASIBLE) { fallback(res, RefStatus::Infeasible, z0); return res; }
        if (d.status != REF_QP_SUCCESS) { fallback(res, RefStatus::QpFailure, z0); return res; }
        if (it.stationarity <= options.tol_stationarity && it.constraint_residual <= options.tol_constraint) {
            status = RefStatus::Success;
            break;
        }
        Eigen::MatrixXd step(N_, nu_);
        for (int i = 0; i < N_; ++i) step.row(i) = d.du[i].transpose();
        RefIteration& rec = res.iterations.back();
        if (merit_mode) {
            // penalty on hard output rows: above their largest multiplier, never decreasing in a solve
            double lam_hard = 0;
            for (int i = 0; i < N_; ++i)
                for (int r = 0; r < ng(); ++r)
                    if (rows_[r].kind == Row::Kind::Output && !rows_[r].soft)
                        lam_hard = std::max({lam_hard, d.lam_lg[i](r), d.lam_ug[i](r)});
            mu_h = std::max({mu_h, 10.0, 1.1 * lam_hard});
            rec.mu_h = mu_h;
            rec.model_decrease = qp_model_decrease(it.qp, d);
            rec.predicted_decrease = predicted_merit_decrease(it.qp, d, mu_h);
            rec.merit_0 = merit(dU, mu_h);
            rec.merit_accepted = rec.merit_0;
            if (rec.predicted_decrease <= merit_resolution(rec.merit_0)) {
                // converged: no decrease of φ the line search could resolve is predicted
                status = it.constraint_residual <= options.tol_constraint ? RefStatus::Success : RefStatus::MinStep;
                break;
            }
            double alpha = 1.0;
            bool accepted = false;
            for (int t = 0; t < options.max_line_search_steps; ++t, alpha *= 0.5) {
                const Eigen::MatrixXd trial = dU + alpha * step;
                const double phi = merit(trial, mu_h);
                rec.line_search_trials = t + 1;
                if (std::isfinite(phi) && phi <= rec.merit_0 - 1e-4 * alpha * rec.predicted_decrease) {
                    accepted = true;
                    rec.alpha = alpha;
                    rec.merit_accepted = phi;
                    dU = trial;
                    simulate(z0, dU, Z, Y);
                    break;
                }
            }
            rec.dU_after = dU;
            rec.Z_after = Z;
            if (!accepted) { status = RefStatus::MinStep; break; }
        } else {
            // full step on (Δu, z); z_0 stays the measurement (dz_0 = 0)
            dU += step;
            for (int i = 1; i <= N_; ++i) Z.row(i) += d.dz[i].transpose();
            rec.alpha = 1.0;
            rec.dU_after = dU;
            rec.Z_after = Z;
        }
    }
    res.status = status;
    res.max_defect = merit_mode ? 0.0 : max_defect(dU, Z);
    finish(res, du_to_plan(dU, u_prev), z0);
    return res;
}

// ---- RTI ----

RefStatus ReferenceSolver::prepare() {
    if (have_plan_) {
        rti_z0_ = plan_z_.row(1).transpose();  // the state the previous plan predicts for this cycle
    } else {
        require_z0();
        rti_z0_ = z0_;
    }
    rti_start_ = start_plan(up_of(rti_z0_));
    rti_dU_ = plan_to_du(rti_start_, up_of(rti_z0_));
    Eigen::MatrixXd Y;
    simulate(rti_z0_, rti_dU_, rti_Z_, Y);
    rti_qp_ = build_qp(rti_dU_, rti_Z_);
    // RTI's trust region (options.rti_input_step_limit): the input rows move at most that fraction of
    // the input's range from the plan
    if (options.rti_input_step_limit > 0) {
        const Eigen::VectorXd lo = row_lower(), hi = row_upper();
        for (int i = 0; i < N_; ++i)
            for (int k = 0; k < ng(); ++k)
                if (rows_[k].kind == Row::Kind::Input) {
                    const double t = options.rti_input_step_limit * (hi(k) - lo(k));
                    rti_qp_.lg[i](k) = std::max(rti_qp_.lg[i](k), -t);
                    rti_qp_.ug[i](k) = std::min(rti_qp_.ug[i](k), t);
                }
    }
    prepared_ = true;
    return RefStatus::Ready;
}

RefResult ReferenceSolver::feedback() {
    if (!prepared_) throw std::logic_error("ReferenceSolver::feedback: prepare() first");
    require_z0();
    prepared_ = false;
    RefResult res;
    const Eigen::VectorXd z0 = z0_;
    res.u_start = rti_start_;
    if (!z0.allFinite() || !finite(rti_Z_) || !qp_finite(rti_qp_)) { fallback(res, RefStatus::NanDetected, z0); return res; }
    RefIteration it;
    it.dU = rti_dU_;
    it.Z = rti_Z_;
    it.qp = rti_qp_;
    it.qp.dz0 = z0 - rti_z0_;
    it.qp_solution = solve_reference_qp(it.qp, options.qp_tolerance, options.qp_max_iterations, options.qp_complementarity_tolerance);
    const RefQpSolution& d = it.qp_solution;
    res.qp_iterations = d.iterations;
    it.stationarity = qp_hessian_step_norm(it.qp, d);
    it.constraint_residual = max_hard_violation(rti_dU_, rti_Z_) + max_defect(rti_dU_, rti_Z_);
    Eigen::MatrixXd dU = rti_dU_, Z = rti_Z_;
    for (int i = 0; i < N_; ++i) dU.row(i) += d.du[i].transpose();
    for (int i = 0; i <= N_; ++i) Z.row(i) += d.dz[i].transpose();
    it.alpha = 1.0;
    it.dU_after = dU;
    it.Z_after = Z;
    res.iterations.push_back(it);
    res.stationarity = it.stationarity;
    res.constraint_residual = it.constraint_residual;
    if (!finite(dU) || !finite(Z)) { fallback(res, RefStatus::NanDetected, z0); return res; }
    if (d.status == REF_QP_INFEASIBLE) { fallback(res, RefStatus::Infeasible, z0); return res; }
    if (d.status != REF_QP_SUCCESS) { fallback(res, RefStatus::QpFailure, z0); return res; }
    res.status = RefStatus::Success;
    res.max_defect = max_defect(dU, Z);
    finish(res, du_to_plan(dU, up_of(z0)), z0);
    return res;
}

}  // namespace nmpcgen
