#include "reference_solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <unsupported/Eigen/AutoDiff>

namespace nmpcgen {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool finite(const Eigen::MatrixXd& m) { return m.allFinite(); }

}  // namespace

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

double ReferenceSolver::largest_hard_multiplier(const RefQpSolution& sol) const {
    double lam = 0;
    for (int i = 0; i < N_; ++i)
        for (int r = 0; r < ng(); ++r)
            if (rows_[r].kind == Row::Kind::Output && !rows_[r].soft) lam = std::max({lam, sol.lam_lg[i](r), sol.lam_ug[i](r)});
    return lam;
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
    // the hardware bounds, then (stage by stage) the rate bounds without leaving them, as the generated
    // solver's finish() does
    Eigen::MatrixXd plan = plan_in;
    for (int i = 0; i < N_; ++i)
        for (int j = 0; j < nu_; ++j) plan(i, j) = std::clamp(plan(i, j), u_lo_(j), u_hi_(j));
    plan = clamp_plan(plan, up_of(z0));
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
    // Levenberg-Marquardt factor of the next QP (0: none), after a line search without decrease
    const double damping_start = 0.1, damping_max = 1e5;
    const double eps = merit_resolution(1.0) / 1000, stall = 1e-6 + 20000 * eps;
    double damping = 0;
    for (int k = 0; k < options.max_sqp_iterations; ++k) {
        if (!finite(Z) || !finite(dU)) { fallback(res, RefStatus::NanDetected, z0); return res; }
        RefIteration it;
        it.dU = dU;
        it.Z = Z;
        it.qp = build_qp(dU, Z);
        if (damping > 0) {
            // + damping x the largest diagonal entry of the Hessian in Δu (normalised units) on every Δu
            double h = 0;
            for (int i = 0; i < N_; ++i)
                for (int j = 0; j < nu_; ++j) h = std::max(h, it.qp.R[i](j, j) * s_u_(j) * s_u_(j));
            if (!(h > 0)) h = 1;
            for (int i = 0; i < N_; ++i)
                for (int j = 0; j < nu_; ++j) it.qp.R[i](j, j) += damping * h / (s_u_(j) * s_u_(j));
        }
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
            mu_h = std::max({mu_h, 10.0, 1.1 * largest_hard_multiplier(d)});
            rec.mu_h = mu_h;
            rec.model_decrease = qp_model_decrease(it.qp, d);
            rec.predicted_decrease = predicted_merit_decrease(it.qp, d, mu_h);
            rec.merit_0 = merit(dU, mu_h);
            rec.merit_accepted = rec.merit_0;
            const RefStatus converged = it.constraint_residual <= options.tol_constraint ? RefStatus::Success : RefStatus::MinStep;
            const double res_phi = merit_resolution(rec.merit_0);
            bool probe = false;
            if (rec.predicted_decrease <= res_phi) {
                // converged: no decrease of φ the line search could resolve is predicted, unless pred
                // is below −resolution (the QP's inaccuracy): then the full step on plain decrease
                if (!(rec.predicted_decrease < -res_phi)) { status = converged; break; }
                probe = true;
            }
            double alpha = 1.0;
            bool accepted = false, stalled = false;
            const int trials = probe ? 1 : options.max_line_search_steps + 4;
            for (int t = 0; t < trials; ++t, alpha *= 0.5) {
                const Eigen::MatrixXd trial = dU + alpha * step;
                const double phi = merit(trial, mu_h);
                rec.line_search_trials = t + 1;
                const bool armijo = !probe && t < options.max_line_search_steps;
                if (std::isfinite(phi) && (armijo ? phi <= rec.merit_0 - 1e-4 * alpha * rec.predicted_decrease : phi < rec.merit_0 - res_phi)) {
                    accepted = true;
                    stalled = !armijo && !probe && rec.merit_0 - phi <= stall * rec.merit_0;
                    rec.alpha = alpha;
                    rec.merit_accepted = phi;
                    dU = trial;
                    simulate(z0, dU, Z, Y);
                    break;
                }
            }
            rec.dU_after = dU;
            rec.Z_after = Z;
            if (probe && !accepted) { status = converged; break; }
            if (stalled) { status = converged; break; }
            if (accepted) {
                damping = damping > damping_start ? damping / 100 : 0;
                continue;
            }
            // no decrease: the same iterate's QP again, damped; a minimum at φ's resolution past damping_max
            if (damping >= damping_max) { status = converged; break; }
            if (k + 1 == options.max_sqp_iterations) { status = RefStatus::MinStep; break; }
            damping = damping > 0 ? 100 * damping : damping_start;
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
    if (options.rti_preparation_iterations > 0 && have_plan_) {
        // advanced step: the SQP's iterations from the predicted state (from the shifted plan), and the
        // linearisation at the plan they return; z_0 is the last measurement again after them
        const Eigen::VectorXd z0_measured = z0_;
        const SolverOptions rti_options = options;
        options.mode = SolverOptions::Mode::Sqp;
        options.max_sqp_iterations = options.rti_preparation_iterations;
        z0_ = rti_z0_;
        rti_start_ = solve().u;
        options = rti_options;
        z0_ = z0_measured;
    } else {
        rti_start_ = start_plan(up_of(rti_z0_));
    }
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
    if (options.globalization == SolverOptions::Globalization::MeritBacktracking) {
        // the acceptance test: du + alpha d.du from the measured z_0, alpha = 1, 1/2, ...
        // (max_line_search_steps trials, at least one), kept at the first alpha whose φ is no larger
        // than the prepared plan's (alpha = 0, from the same z_0), else the prepared plan; the full step
        // also when its φ is no larger than the QP model's φ of the prepared plan (φ at the
        // linearisation plus the model's change by dz_0 through A, du = 0)
        RefIteration& rec = res.iterations.back();
        rec.mu_h = std::max(10.0, 1.1 * largest_hard_multiplier(d));
        RefQpSolution d0 = d;
        d0.dz[0] = it.qp.dz0;
        for (int i = 0; i < N_; ++i) {
            d0.du[i].setZero();
            d0.dz[i + 1] = it.qp.A[i] * d0.dz[i];
        }
        rec.merit_model_0 = cost(rti_dU_, rti_Z_) + soft_penalty(rti_dU_, rti_Z_) + rec.mu_h * hard_output_violation(rti_dU_, rti_Z_) -
                            predicted_merit_decrease(it.qp, d0, rec.mu_h);
        rec.merit_0 = merit(rti_dU_, rec.mu_h);
        rec.merit_accepted = rec.merit_0;
        rec.alpha = 0;
        Eigen::MatrixXd step(N_, nu_);
        for (int i = 0; i < N_; ++i) step.row(i) = d.du[i].transpose();
        const int trials = std::max(1, options.max_line_search_steps);
        double alpha = 1.0;
        dU = rti_dU_;
        for (int t = 0; t < trials; ++t, alpha *= 0.5) {
            const Eigen::MatrixXd trial = rti_dU_ + alpha * step;
            const double phi = merit(trial, rec.mu_h);
            rec.line_search_trials = t + 1;
            if (phi <= rec.merit_0 || (t == 0 && phi <= rec.merit_model_0)) {
                rec.alpha = alpha;
                rec.merit_accepted = phi;
                dU = trial;
                break;
            }
        }
        Eigen::MatrixXd Y;
        simulate(z0, dU, Z, Y);
        rec.dU_after = dU;
        rec.Z_after = Z;
        res.max_defect = 0;
    }
    finish(res, du_to_plan(dU, up_of(z0)), z0);
    return res;
}

}  // namespace nmpcgen
