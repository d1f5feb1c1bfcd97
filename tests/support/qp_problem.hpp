// An OCP QP in plain Eigen form (docs/formulation.md, "The QP"), random instances of it, and a direct
// check of its KKT conditions. Used to test the generated QP solvers independently of the reference.
#pragma once

#include <algorithm>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>

struct QpProblem {
    int N = 0, nz = 0, nu = 0, ng = 0;
    std::vector<Eigen::MatrixXd> A, B, Q, S, R, C, D;  // Q: N+1 entries
    std::vector<Eigen::VectorXd> b, q, r, lg, ug, zl, zu, Zl, Zu;
    std::vector<std::vector<int>> has_lg, has_ug, soft;
    Eigen::VectorXd dz0;
    bool skip_dynamics_multipliers = false;  // the QP struct's flag of that name
    // optional: the same Hessians as factor and remainder (the QP struct's hessian_factor; qp.h):
    // [Q S'; S R] = [Lz Lu]'[Lz Lu] + [diag(Qd) Sd'; Sd Rd]. When given, the adapter passes only these
    // and fills Q, S, R with NaN, so a method that read them would fail.
    std::vector<Eigen::MatrixXd> Lz, Lu, Sd, Rd;  // Lz: N+1 entries
    std::vector<Eigen::VectorXd> Qd;              // N+1 entries
    // optional: a warm start as a solver leaves it in the struct (lam_lg, lam_ug, sl, su of the last solve);
    // when given, the adapter sets them and warm_start = 1
    std::vector<Eigen::VectorXd> warm_lam_lg, warm_lam_ug, warm_sl, warm_su;
    double complementarity_tolerance = 0;  // the QP struct's field (0: the residual tolerance)
};

struct QpResult {
    int status = -1, iterations = 0;
    int cumulative = -1, simple_rows = -1;  // condensed method only: its choice of unknowns, its simple rows
    std::vector<Eigen::VectorXd> dz, du, pi, lam_lg, lam_ug, sl, su;
};

struct GeneratedQp {
    std::string name;
    int N, nz, nu, ng, nl;  // nl: rows of the Hessian factor (<NAME>_QP_NL)
    bool is_float;
    std::string method;  // <NAME>_QP_METHOD: "riccati", "condensed" or "active_set"
    std::function<QpResult(const QpProblem&, int max_iterations, double tolerance)> solve;
    // qp_prepare on the matrices of the first problem, then qp_solve_prepared with the vectors and
    // bounds of the second (their matrices must be the same)
    std::function<QpResult(const QpProblem& matrices, const QpProblem& p, int max_iterations, double tolerance)> solve_prepared;
    // solves `first`, then `second` in the same struct with warm_start = warm; with poison, the
    // multipliers and soft slacks left by the first solve are overwritten with NaN before the second
    std::function<QpResult(const QpProblem& first, const QpProblem& second, int max_iterations, double tolerance, int warm,
                           bool poison)>
        solve_after;
};

inline std::vector<GeneratedQp>& generated_qps() {
    static std::vector<GeneratedQp> q;
    return q;
}

struct KktResiduals {
    double stationarity = 0, dynamics = 0, primal = 0, dual = 0, complementarity = 0;
    double worst() const { return std::max({stationarity, dynamics, primal, dual, complementarity}); }
};

// The KKT conditions written out once more, independently of both solvers:
//   stationarity in dz_i (i >= 1), du_i and the soft slacks, dynamics, row feasibility, lam >= 0,
//   slack multipliers >= 0 and complementarity of every side.
inline KktResiduals qp_kkt(const QpProblem& p, const QpResult& s) {
    KktResiduals k;
    auto upd = [](double& m, double v) { m = std::max(m, std::abs(v)); };
    for (int i = 0; i <= p.N; ++i) {
        Eigen::VectorXd gz = p.Q[i] * s.dz[i] + p.q[i];
        if (i < p.N) {
            gz += p.S[i].transpose() * s.du[i] + p.A[i].transpose() * s.pi[i] - p.C[i].transpose() * (s.lam_lg[i] - s.lam_ug[i]);
            Eigen::VectorXd gu = p.R[i] * s.du[i] + p.S[i] * s.dz[i] + p.r[i] + p.B[i].transpose() * s.pi[i] -
                                 p.D[i].transpose() * (s.lam_lg[i] - s.lam_ug[i]);
            for (int a = 0; a < p.nu; ++a) upd(k.stationarity, gu(a));
            const Eigen::VectorXd dyn = p.A[i] * s.dz[i] + p.B[i] * s.du[i] + p.b[i] - s.dz[i + 1];
            for (int a = 0; a < p.nz; ++a) upd(k.dynamics, dyn(a));
            const Eigen::VectorXd v = p.C[i] * s.dz[i] + p.D[i] * s.du[i];
            for (int j = 0; j < p.ng; ++j) {
                const bool soft = p.soft[i][j];
                if (p.has_lg[i][j]) {
                    const double sl = soft ? s.sl[i](j) : 0.0;
                    const double margin = v(j) - p.lg[i](j) + sl;
                    k.primal = std::max(k.primal, std::max(0.0, -margin));
                    k.dual = std::max(k.dual, std::max(0.0, -s.lam_lg[i](j)));
                    upd(k.complementarity, s.lam_lg[i](j) * margin);
                    if (soft) {
                        const double lam_s = p.Zl[i](j) * sl + p.zl[i](j) - s.lam_lg[i](j);  // multiplier of sl >= 0
                        k.primal = std::max(k.primal, std::max(0.0, -sl));
                        k.dual = std::max(k.dual, std::max(0.0, -lam_s));
                        upd(k.complementarity, lam_s * sl);
                    }
                } else {
                    upd(k.dual, s.lam_lg[i](j));
                }
                if (p.has_ug[i][j]) {
                    const double su = soft ? s.su[i](j) : 0.0;
                    const double margin = p.ug[i](j) - v(j) + su;
                    k.primal = std::max(k.primal, std::max(0.0, -margin));
                    k.dual = std::max(k.dual, std::max(0.0, -s.lam_ug[i](j)));
                    upd(k.complementarity, s.lam_ug[i](j) * margin);
                    if (soft) {
                        const double lam_s = p.Zu[i](j) * su + p.zu[i](j) - s.lam_ug[i](j);
                        k.primal = std::max(k.primal, std::max(0.0, -su));
                        k.dual = std::max(k.dual, std::max(0.0, -lam_s));
                        upd(k.complementarity, lam_s * su);
                    }
                } else {
                    upd(k.dual, s.lam_ug[i](j));
                }
            }
        }
        if (i > 0) {
            gz -= s.pi[i - 1];
            for (int a = 0; a < p.nz; ++a) upd(k.stationarity, gz(a));
        }
    }
    for (int a = 0; a < p.nz; ++a) upd(k.dynamics, s.dz[0](a) - p.dz0(a));
    return k;
}

// Random instance: positive definite stage Hessians, dynamics with spectral radius around 1, rows with
// one or two sides, some soft. Feasible by construction: the bounds are placed around the row values of
// a random trajectory (at distance up to bound_width), so the optimum usually has several active rows.
// dz0 is 0, or random of that scale (the trajectory then starts there).
inline QpProblem random_qp(int N, int nz, int nu, int ng, std::mt19937& rng, double bound_width = 1.0, double dz0_scale = 0) {
    std::normal_distribution<double> n01(0, 1);
    std::uniform_real_distribution<double> u01(0, 1);
    auto randm = [&](int r, int c) { Eigen::MatrixXd m(r, c); for (int i = 0; i < r; ++i) for (int j = 0; j < c; ++j) m(i, j) = n01(rng); return m; };
    auto randv = [&](int n) { Eigen::VectorXd v(n); for (int i = 0; i < n; ++i) v(i) = n01(rng); return v; };
    QpProblem p;
    p.N = N; p.nz = nz; p.nu = nu; p.ng = ng;
    for (int i = 0; i <= N; ++i) {
        const Eigen::MatrixXd M = randm(nz + nu, nz + nu);
        const Eigen::MatrixXd H = M * M.transpose() / (nz + nu) + 0.1 * Eigen::MatrixXd::Identity(nz + nu, nz + nu);
        p.Q.push_back(H.topLeftCorner(nz, nz));
        p.q.push_back(randv(nz));
        if (i == N) break;
        p.R.push_back(H.bottomRightCorner(nu, nu));
        p.S.push_back(H.bottomLeftCorner(nu, nz));
        p.r.push_back(randv(nu));
        p.A.push_back(randm(nz, nz) / std::sqrt(static_cast<double>(nz)));
        p.B.push_back(randm(nz, nu) / std::sqrt(static_cast<double>(nu)));
        p.b.push_back(0.1 * randv(nz));
        p.C.push_back(randm(ng, nz) / std::sqrt(static_cast<double>(nz + nu)));
        p.D.push_back(randm(ng, nu) / std::sqrt(static_cast<double>(nz + nu)));
        Eigen::VectorXd lg(ng), ug(ng), zl(ng), zu(ng), Zl(ng), Zu(ng);
        std::vector<int> hl(ng), hu(ng), sf(ng);
        for (int j = 0; j < ng; ++j) {
            const int kind = static_cast<int>(u01(rng) * 4);  // 0 lower, 1 upper, 2 both, 3 both
            hl[j] = kind != 1;
            hu[j] = kind != 0;
            lg(j) = -bound_width * u01(rng);  // shifted by the feasible trajectory's row values below
            ug(j) = bound_width * u01(rng);
            sf[j] = u01(rng) < 0.3;
            zl(j) = sf[j] ? 0.1 + u01(rng) : 0.0;
            zu(j) = sf[j] ? 0.1 + u01(rng) : 0.0;
            Zl(j) = sf[j] ? 1 + 10 * u01(rng) : 0.0;
            Zu(j) = sf[j] ? 1 + 10 * u01(rng) : 0.0;
        }
        p.lg.push_back(lg); p.ug.push_back(ug); p.zl.push_back(zl); p.zu.push_back(zu); p.Zl.push_back(Zl); p.Zu.push_back(Zu);
        p.has_lg.push_back(hl); p.has_ug.push_back(hu); p.soft.push_back(sf);
    }
    p.dz0 = dz0_scale > 0 ? Eigen::VectorXd(dz0_scale * randv(nz)) : Eigen::VectorXd::Zero(nz);
    Eigen::VectorXd z = p.dz0;
    for (int i = 0; i < N; ++i) {
        const Eigen::VectorXd u = 0.5 * randv(nu);
        const Eigen::VectorXd v = p.C[i] * z + p.D[i] * u;
        p.lg[i] += v;
        p.ug[i] += v;
        z = p.A[i] * z + p.B[i] * u + p.b[i];
    }
    return p;
}

// A random QP with the structure of the solver's Δu augmentation (docs/formulation.md): the last nu
// states are the previous inputs up (up_{i+1} = up_i + du_i exactly), rows 0..nu-1 of every stage are
// the input rows u_i = up_i + du_i (C = [0 I], D = I) and, with rate_rows, rows nu..2nu-1 are the rate
// rows du_i (C = 0, D = I); the other rows stay random. Bounds around a feasible trajectory, as in
// random_qp. Needs nz > nu and ng >= nu (2 nu with rate_rows).
inline QpProblem augmented_qp(int N, int nz, int nu, int ng, bool rate_rows, std::mt19937& rng) {
    std::normal_distribution<double> n01(0, 1);
    std::uniform_real_distribution<double> u01(0, 1);
    QpProblem p = random_qp(N, nz, nu, ng, rng);
    const int nx = nz - nu;
    for (int i = 0; i < N; ++i) {
        p.A[i].bottomRows(nu).setZero();
        p.A[i].bottomRightCorner(nu, nu).setIdentity();
        p.B[i].bottomRows(nu).setIdentity();
        p.b[i].tail(nu).setZero();
        for (int j = 0; j < nu; ++j) {
            p.C[i].row(j).setZero();
            p.C[i](j, nx + j) = 1;
            p.D[i].row(j).setZero();
            p.D[i](j, j) = 1;
            if (rate_rows) {
                p.C[i].row(nu + j).setZero();
                p.D[i].row(nu + j).setZero();
                p.D[i](nu + j, j) = 1;
            }
        }
    }
    p.dz0 = Eigen::VectorXd::Zero(nz);
    Eigen::VectorXd z = p.dz0;
    for (int i = 0; i < N; ++i) {
        Eigen::VectorXd u(nu);
        for (int a = 0; a < nu; ++a) u(a) = 0.5 * n01(rng);
        const Eigen::VectorXd v = p.C[i] * z + p.D[i] * u;
        for (int j = 0; j < ng; ++j) {
            p.lg[i](j) = v(j) - u01(rng);
            p.ug[i](j) = v(j) + u01(rng);
        }
        z = p.A[i] * z + p.B[i] * u + p.b[i];
    }
    return p;
}

// The Hessians of p replaced by a Gauss-Newton-like factor of nl rows plus a remainder, given both ways:
// Q, S, R = L'L + remainder, and the factor fields. The remainder [diag(Qd) Sd'; Sd Rd] has Qd > 0 but
// for one entry 0 where nz > nu (a skipped entry; Sd's column there is 0), a dense Sd, and a dense
// symmetric Rd = Sd diag(Qd)^-1 Sd' + M M' + diag(>= 0.1): its Schur complement is positive definite, so
// the remainder is positive semi-definite and H positive definite in du. The terminal factor is all
// zero when zero_terminal (a spec without terminal cost).
inline QpProblem with_hessian_factor(QpProblem p, int nl, bool zero_terminal, std::mt19937& rng) {
    std::normal_distribution<double> n01(0, 1);
    std::uniform_real_distribution<double> u01(0, 1);
    const int nz = p.nz, nu = p.nu;
    p.Lz.clear(); p.Lu.clear(); p.Qd.clear(); p.Sd.clear(); p.Rd.clear();
    for (int i = 0; i <= p.N; ++i) {
        Eigen::MatrixXd L(nl, nz + nu);
        for (int l = 0; l < nl; ++l)
            for (int c = 0; c < nz + nu; ++c) L(l, c) = (i == p.N && zero_terminal) ? 0.0 : n01(rng) / std::sqrt(static_cast<double>(nl));
        Eigen::VectorXd qd(nz);
        for (int a = 0; a < nz; ++a) qd(a) = 0.1 + u01(rng);
        if (nz > nu) qd(0) = 0;
        p.Lz.push_back(L.leftCols(nz));
        p.Qd.push_back(qd);
        p.Q[i] = L.leftCols(nz).transpose() * L.leftCols(nz);
        p.Q[i].diagonal() += qd;
        if (i == p.N) break;
        Eigen::MatrixXd sd = Eigen::MatrixXd::Zero(nu, nz), M(nu, nu);
        for (int k = 0; k < nu; ++k) {
            for (int c = 0; c < nz; ++c) sd(k, c) = qd(c) > 0 ? 0.3 * n01(rng) : 0.0;
            for (int c = 0; c < nu; ++c) M(k, c) = n01(rng) / std::sqrt(static_cast<double>(nu));
        }
        Eigen::VectorXd iqd(nz);
        for (int c = 0; c < nz; ++c) iqd(c) = qd(c) > 0 ? 1 / qd(c) : 0.0;
        Eigen::MatrixXd rd = sd * iqd.asDiagonal() * sd.transpose() + M * M.transpose();
        for (int k = 0; k < nu; ++k) rd(k, k) += 0.1 + u01(rng);
        rd = (rd + rd.transpose()).eval() / 2;  // symmetric to the bit
        p.Lu.push_back(L.rightCols(nu));
        p.Sd.push_back(sd);
        p.Rd.push_back(rd);
        p.S[i] = L.rightCols(nu).transpose() * L.leftCols(nz) + sd;
        p.R[i] = L.rightCols(nu).transpose() * L.rightCols(nu) + rd;
    }
    return p;
}

// p without its factor fields: the same QP given by Q, S, R only
inline QpProblem without_hessian_factor(QpProblem p) {
    p.Lz.clear(); p.Lu.clear(); p.Qd.clear(); p.Sd.clear(); p.Rd.clear();
    return p;
}
