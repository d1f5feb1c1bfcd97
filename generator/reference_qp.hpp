// The reference OCP QP solver: the QP of docs/formulation.md, its data and solution in Eigen, solved by a
// primal-dual interior-point method on the FULL sparse KKT system factored by SuiteSparse (UMFPACK), and
// the QP's KKT conditions checked directly from its data. It shares no code with the C QP solvers, which
// are checked against it; clarity wins over speed.
//
// Choices where docs/formulation.md leaves room (the generated QP solvers must make the same ones):
//   - μ = tᵀλ/m counts every existing side of every row plus the bounds sl ≥ 0, su ≥ 0 of soft rows.
//   - QP infeasibility (status 7) is decided only after the interior point fails, by a phase-1 problem.
#pragma once

#include <vector>

#include <Eigen/Dense>

namespace nmpcgen {

// The OCP QP of docs/formulation.md ("The QP"):
//   minimise Σ_i ½[dz_i;du_i]ᵀ[Q_i S_iᵀ; S_i R_i][dz_i;du_i] + q_iᵀdz_i + r_iᵀdu_i + ½dz_NᵀQ_N dz_N + q_Nᵀdz_N
//            + Σ soft sides (zl·sl + ½Zl·sl² , zu·su + ½Zu·su²)
//   s.t. dz_0 = dz0,  dz_{i+1} = A_i dz_i + B_i du_i + b_i,
//        C_i dz_i + D_i du_i + sl ≥ lg_i (rows with has_lower), C_i dz_i + D_i du_i − su ≤ ug_i (has_upper),
//        sl, su ≥ 0 (only on soft rows; hard rows have no slack).
struct RefQp {
    int N = 0, nz = 0, nu = 0, ng = 0;
    std::vector<Eigen::MatrixXd> A, B;     // N of nz x nz, nz x nu
    std::vector<Eigen::VectorXd> b;        // N of nz
    std::vector<Eigen::MatrixXd> Q, S, R;  // N of nz x nz, nu x nz, nu x nu (Q, R symmetric)
    std::vector<Eigen::VectorXd> q, r;     // N of nz, nu
    std::vector<Eigen::MatrixXd> C, D;     // N of ng x nz, ng x nu
    std::vector<Eigen::VectorXd> lg, ug;   // N of ng (an absent side's value is ignored)
    std::vector<std::vector<bool>> has_lower, has_upper, soft;  // N x ng
    std::vector<Eigen::VectorXd> zl, zu, Zl, Zu;                // N of ng (used on soft rows only)
    Eigen::MatrixXd Q_N;                   // nz x nz
    Eigen::VectorXd q_N;                   // nz
    Eigen::VectorXd dz0;                   // nz

    // All blocks zero for these sizes; no row has a side; no row is soft.
    void resize(int N, int nz, int nu, int ng);
};

enum RefQpStatus { REF_QP_SUCCESS = 0, REF_QP_FAILURE = 4, REF_QP_INFEASIBLE = 7 };

// Multipliers follow the HPIPM/acados convention: the Lagrangian is
//   f + Σ_i pi_iᵀ(A_i dz_i + B_i du_i + b_i − dz_{i+1}) − Σ lam_lg·(lower margin) − Σ lam_ug·(upper margin)
// so stationarity in dz_i (i ≥ 1) reads Q_i dz_i + S_iᵀdu_i + q_i + A_iᵀpi_i − pi_{i−1} − C_iᵀ(lam_lg − lam_ug) = 0.
struct RefQpSolution {
    std::vector<Eigen::VectorXd> dz;              // N+1 of nz
    std::vector<Eigen::VectorXd> du;              // N of nu
    std::vector<Eigen::VectorXd> lam_lg, lam_ug;  // N of ng (0 on absent sides)
    std::vector<Eigen::VectorXd> sl, su;          // N of ng (0 on hard rows and absent sides)
    std::vector<Eigen::VectorXd> pi;              // N of nz
    int iterations = 0;                           // Newton steps of the interior-point method
    int status = REF_QP_FAILURE;                  // RefQpStatus
    // The interior-point residuals at the returned point (of the phase-1 problem when INFEASIBLE).
    double res_dual = 0, res_primal = 0, res_dynamics = 0, mu = 0;
};

// Mehrotra predictor-corrector interior-point method on the full sparse KKT system (UMFPACK LU).
// Termination (docs/formulation.md): max(‖r_dual‖∞, ‖r_primal‖∞, ‖r_dynamics‖∞) ≤ tol and μ = tᵀλ/m ≤
// min(tol, mu_tol) (tol where mu_tol is not > 0),
// checked before every Newton step; otherwise at most max_iter steps. A QP that did not converge is
// classified by a phase-1 problem (minimise the sum of constraint violations): a least total violation
// above max(1e-6, 10·tol) gives REF_QP_INFEASIBLE (and the least-violation point is returned), else
// REF_QP_FAILURE (the last iterate is returned). Every returned number is finite.
// Throws std::invalid_argument when the block sizes disagree with N, nz, nu, ng.
RefQpSolution solve_reference_qp(const RefQp& qp, double tol, int max_iter, double mu_tol = 0);

// Every number of the QP data is finite.
bool qp_finite(const RefQp& qp);

// KKT conditions of a QP solution, checked directly from the QP data (usable on any solver's output).
// The multipliers of the slack bounds sl ≥ 0, su ≥ 0 are not part of RefQpSolution: they follow from
// slack stationarity (nu_l = zl + Zl·sl − lam_lg) and are checked for sign and complementarity.
struct RefQpKkt {
    double stationarity = 0;     // ‖∇_{dz_1..dz_N, du} L‖∞
    double primal = 0;           // ‖dz_0 − dz0‖∞, ‖defects‖∞, largest side violation, largest −slack
    double dual = 0;             // largest −λ over all sides and slack bounds
    double complementarity = 0;  // largest |λ · margin| over all sides and slack bounds
    double max() const;
};
RefQpKkt qp_kkt_residuals(const RefQp& qp, const RefQpSolution& sol);

// Objective of the QP at a solution, slack penalties included.
double qp_objective(const RefQp& qp, const RefQpSolution& sol);
// ‖H d‖∞ over the (dz, du) blocks of all stages and the terminal block: the SQP stationarity measure.
double qp_hessian_step_norm(const RefQp& qp, const RefQpSolution& sol);
// gᵀd + ½dᵀHd over the (dz, du) blocks only (no slacks): the model decrease of the line search.
double qp_model_decrease(const RefQp& qp, const RefQpSolution& sol);

}  // namespace nmpcgen
