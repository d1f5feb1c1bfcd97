#include "reference_qp.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Sparse>
#include <Eigen/UmfPackSupport>

namespace nmpcgen {

namespace {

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

bool qp_finite(const RefQp& p) {
    bool ok = p.Q_N.allFinite() && p.q_N.allFinite() && p.dz0.allFinite();
    for (int i = 0; i < p.N; ++i)
        ok = ok && p.A[i].allFinite() && p.B[i].allFinite() && p.b[i].allFinite() && p.Q[i].allFinite() &&
             p.S[i].allFinite() && p.R[i].allFinite() && p.q[i].allFinite() && p.r[i].allFinite() &&
             p.C[i].allFinite() && p.D[i].allFinite() && p.lg[i].allFinite() && p.ug[i].allFinite();
    return ok;
}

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

}  // namespace nmpcgen
