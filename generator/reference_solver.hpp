// The reference NMPC solver: docs/formulation.md implemented as plainly as possible, in Eigen, on the
// Eigen reference model (reference_model.hpp), with Jacobians from Eigen's AutoDiff and every QP solved
// by the reference QP solver (reference_qp.hpp).
// It shares no code with the C templates: the generated solver (Riccati recursion, hand-derived
// Jacobians) is checked against it iterate by iterate, so clarity wins over speed everywhere here.
//
// Data layout (identical to the generated code, see docs/formulation.md):
//   z = [ x (NX: LSTM c then h, layer by layer) ; yf (NF) ; up (NU) ]        NZ = NX + NF + NU
//   fb[0..NF-1]: the outputs that the network reads back (source "output" in network.inputs), in
//     increasing output index; yf[j] is output fb[j] of the previous cycle.
//   Stage i = 0..N-1 has the decision Δu_i; u_i = up_i + Δu_i; z_{i+1} = [x⁺; y_i[fb]; u_i].
//   General rows of a stage, in this order (NG in all):
//     1. one row per input j = 0..NU-1 (input index order), value u_j / s_u[j], both sides, hard;
//     2. one row per input that has rate_lower or rate_upper (increasing j), value Δu_j / s_u[j];
//     3. one row per output with lower or upper (increasing output index), value y_o / s_y[o],
//        hard or soft as the spec says.
//   Row values, bounds, residuals and slack penalties are in normalised units (divided by s_u / s_y).
//   Matrices of trajectories have one row per stage: dU and plans N x NU, Z (N+1) x NZ (row 0 = z_0),
//   Y N x NY (physical units).
//
// Choices where docs/formulation.md leaves room (the generated solver must make the same ones):
//   - H_N = 2·J_NᵀJ_N + ρ·I on dz_N, so H_N = ρ·I when terminal_weight = 0 (ρ on every stage block).
//   - Least-squares residual order: weighted outputs (increasing o), weighted inputs, rate-weighted
//     inputs (increasing j); zero-weight entries are left out (they would add zero rows to J).
//   - SQP iteration k: build the QP at the iterate, solve it, compute ‖H d‖∞ and the constraint
//     residual at the iterate; SUCCESS (no step) if both are below tolerance, else step. sqp_iterations
//     counts the QPs solved; MAXITER after max_iterations QPs and steps, without a further QP.
//   - The line search's predicted reduction is that of the merit function φ itself (an ℓ1-penalty SQP):
//     pred = −(gᵀd + ½dᵀHd) over the (dz, du) blocks + Σ_output rows [P(c) − P(c + C dz + D du)], with P
//     the row's penalty in φ (soft: zl·v + ½Zl·v², hard: μ_h·v, v the violation) and c the margins at the
//     iterate (−lg, ug of the QP); input and rate rows are left out as in φ. μ_h starts each solve at 10
//     and is max(μ_h, 10, 1.1·max λ) over the hard OUTPUT sides of the current QP, updated before pred.
//     pred ≤ 1000·ε·φ(0) (ε the unit roundoff of the spec's precision; pred < 0 only from the QP's own
//     inaccuracy) ends the solve without a step: SUCCESS when the constraint residual is within
//     tol_constraint, else MINSTEP. Otherwise α = 1, ½, … until φ(α) ≤ φ(0) − 10⁻⁴·α·pred.
//     A trial with a non-finite φ is rejected like one without decrease. After max_line_search_steps
//     trials, 4 more halvings accept φ(α) < φ(0) − resolution; pred < −resolution tries only α = 1 on
//     that test (converged if it fails). No decrease with iterations left: the same iterate's QP again
//     with damping·h_max/s_u,j² on every R_i(j,j) (h_max = max R_i(j,j)·s_u,j²), damping 0.1, ×100 per
//     failure, ÷100 after a step (0 below 0.1); converged past 1e5, and after an extra-trial step that
//     lowers φ by ≤ (1e-6 + 20000·ε)·φ(0). MINSTEP only when the last iteration allowed fails. (The
//     generated solver's QP retries after a failure and its rounding allowance on input/rate rows in the
//     constraint residual have no counterpart: the reference's QP is exact and its arithmetic double.)
//   - Warm start: the shifted plan is clamped like the fallback (rate bounds relative to the previous
//     input, then hardware bounds). The first solve holds u_prev unclamped (Δu = 0), as specified.
//   - Returned plans are clamped to the hardware bounds, then stage by stage to the rate bounds without
//     leaving the hardware bounds (a no-op up to the QP tolerance), before the
//     re-simulation; reported stationarity / constraint residual are those of the last QP solved.
//   - RTI feedback returns SUCCESS when its QP succeeds (one iteration, no convergence test).
#pragma once

#include <vector>

#include <Eigen/Dense>

#include "reference_model.hpp"
#include "reference_qp.hpp"
#include "spec.hpp"

namespace nmpcgen {

enum class RefStatus : int {
    Success = 0,
    NanDetected = 1,
    MaxIter = 2,
    MinStep = 3,
    QpFailure = 4,
    Ready = 5,
    Infeasible = 7
};
const char* to_string(RefStatus s);

// One SQP iteration (or the single RTI feedback): the iterate the QP was built at, the QP, its solution.
struct RefIteration {
    Eigen::MatrixXd dU;            // N x NU iterate at which the QP was built
    Eigen::MatrixXd Z;             // (N+1) x NZ
    RefQp qp;
    RefQpSolution qp_solution;
    double stationarity = 0;         // ‖H d‖∞
    double constraint_residual = 0;  // largest hard-row violation + largest defect at (dU, Z)
    // line search (merit_backtracking only; 0 otherwise):
    double mu_h = 0;                 // hard-output penalty weight used in φ
    double merit_0 = 0;              // φ at the iterate
    double merit_accepted = 0;       // φ after the accepted step (φ(0) when none was accepted)
    double merit_model_0 = 0;        // RTI: φ of the prepared plan from the measured z_0 as the QP models it
    double model_decrease = 0;       // gᵀd + ½dᵀHd (least-squares part of the QP model only)
    double predicted_decrease = 0;   // predicted reduction of φ by the QP step (see the choices above)
    int line_search_trials = 0;      // φ evaluations
    double alpha = 0;                // step taken: 1 in fixed_step (RTI too), a power of ½ in merit (RTI's
                                     // acceptance test too); 0 when the iterate converged or no step
                                     // was accepted (RTI: the prepared plan kept)
    Eigen::MatrixXd dU_after;      // the iterate after this iteration (= dU when no step was taken)
    Eigen::MatrixXd Z_after;       // fixed_step: the (Δu, z) iterate after the full step; merit: simulated
};

struct RefResult {
    RefStatus status = RefStatus::QpFailure;
    int sqp_iterations = 0;          // QPs solved (= iterations.size())
    int qp_iterations = 0;           // interior-point steps, all QPs
    Eigen::MatrixXd u;               // N x NU plan, physical, inside the hardware bounds
    Eigen::MatrixXd du;              // N x NU, the changes of the plan (du_0 = u_0 − u_prev)
    Eigen::MatrixXd z;               // (N+1) x NZ forward simulation of u from z_0
    Eigen::MatrixXd y;               // N x NY outputs of that simulation, physical
    Eigen::MatrixXd u_start;         // N x NU plan the solve started from (the fallback plan is its clamp)
    double stationarity = 0;         // of the last QP
    double constraint_residual = 0;  // of the last QP's iterate
    double max_defect = 0;           // of the last iterate before re-simulation (0 in merit_backtracking)
    double cost = 0;                 // J + soft penalties of the returned (re-simulated) trajectory
    std::vector<RefIteration> iterations;
};

class ReferenceSolver {
public:
    // A validated spec with an mpc part; throws std::invalid_argument otherwise.
    explicit ReferenceSolver(const Spec& validated_spec);

    // The spec's solver options; public so tests and `nmpcgen verify` can run to convergence.
    // (qp_method is ignored: the reference always factors the full KKT system.)
    SolverOptions options;

    int N() const { return N_; }
    int nx() const { return nx_; }
    int nf() const { return nf_; }
    int nu() const { return nu_; }
    int ny() const { return ny_; }
    int nz() const { return nz_; }
    int ng() const { return static_cast<int>(rows_.size()); }
    const std::vector<int>& fb() const { return fb_; }
    const ReferenceModel& model() const { return model_; }

    struct Row {
        enum class Kind { Input, Rate, Output } kind;
        int index;  // input or output index
        bool has_lower, has_upper, soft;
    };
    const std::vector<Row>& rows() const { return rows_; }

    // ---- run-time data ----
    // x: NX; y_prev: NY physical (only the fed-back entries are used); u_prev: NU physical.
    void set_initial_state(const Eigen::VectorXd& x, const Eigen::VectorXd& y_prev, const Eigen::VectorXd& u_prev);
    void set_initial_z(const Eigen::VectorXd& z0);
    const Eigen::VectorXd& z0() const { return z0_; }
    // Output references, NY physical (entries of outputs without weight are ignored); stage 0..N
    // (stage N is used by the terminal term only).
    void set_reference(int stage, const Eigen::VectorXd& y_ref);
    void set_reference_all(const Eigen::VectorXd& y_ref);
    const Eigen::MatrixXd& references() const { return yref_; }  // (N+1) x NY
    void set_input_reference(int j, double u_ref);
    void set_output_weight(int o, double w);
    void set_input_weight(int j, double w);
    void set_rate_weight(int j, double w);
    void set_terminal_weight(double w);
    void set_soft_penalties(int o, double zl, double zu, double Zl, double Zu);
    // Bound values (physical). The sides that exist are fixed by the spec: values given for an absent
    // side are ignored; an output or rate without a row throws std::invalid_argument.
    void set_input_bounds(int j, double lower, double upper);
    void set_rate_bounds(int j, double lower, double upper);
    void set_output_bounds(int o, double lower, double upper);
    // Forget the plan: the next solve starts as the first one after construction.
    void reset();
    // Adopt a plan (N x NU, physical; clamped to the hardware bounds) as if this solver had returned it at
    // the current z_0: the next solve warm-starts from it. For lockstep comparisons (nmpcgen verify): after
    // this solver's QP failed where the solver under test succeeded, both continue from the same plan.
    void adopt_plan(const Eigen::MatrixXd& u);

    // ---- solving ----
    // SQP (or, with options.mode == Rti, prepare() followed by feedback()).
    RefResult solve();
    // RTI: shift the plan and linearise at the state the previous plan predicts (before the first
    // solve: at the current z_0, holding u_prev); with options.rti_preparation_iterations > 0 (and a
    // plan) first that many SQP iterations from the predicted state, linearised at their plan. Returns Ready.
    RefStatus prepare();
    // RTI: the measured z_0 enters as dz_0; one QP, one full step.
    RefResult feedback();

    // ---- building blocks (public: the generated solver is compared against them) ----
    struct StageEval {
        Eigen::VectorXd z_next;  // NZ
        Eigen::VectorXd y;       // NY physical
        Eigen::MatrixXd Fz, Fu;  // ∂z⁺/∂z (NZ x NZ), ∂z⁺/∂Δu (NZ x NU)   (only with jacobians)
        Eigen::MatrixXd Yz, Yu;  // ∂y/∂z (NY x NZ), ∂y/∂Δu (NY x NU)
    };
    StageEval eval_stage(const Eigen::VectorXd& z, const Eigen::VectorXd& du, bool jacobians) const;
    // Forward simulation from z0: Z (N+1) x NZ and Y N x NY.
    void simulate(const Eigen::VectorXd& z0, const Eigen::MatrixXd& dU, Eigen::MatrixXd& Z, Eigen::MatrixXd& Y) const;
    // The QP of the SQP at the iterate (dU, Z) (Z row 0 is the linearisation point's z_0; defects
    // b_i = F(z_i, Δu_i) − z_{i+1}); dz0 defaults to zero.
    RefQp build_qp(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z, const Eigen::VectorXd& dz0 = Eigen::VectorXd()) const;
    // Least-squares residual of stage i (i = N: terminal, du ignored) and its Jacobian ∂r/∂(z, Δu).
    Eigen::VectorXd residual(int stage, const Eigen::VectorXd& z, const Eigen::VectorXd& du,
                             const StageEval& ev, Eigen::MatrixXd* jac) const;
    // Row values h (normalised) of a stage; margins are h − lower_n and upper_n − h.
    Eigen::VectorXd row_values(const Eigen::VectorXd& z, const Eigen::VectorXd& du, const Eigen::VectorXd& y) const;
    Eigen::VectorXd row_lower() const;  // normalised, −inf on absent sides
    Eigen::VectorXd row_upper() const;  // normalised, +inf on absent sides
    // Pieces of the merit function at a trajectory (dU, Z) (defects are not looked at).
    double cost(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const;          // J
    double soft_penalty(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const;  // at the violations
    double hard_output_violation(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const;  // Σ max(0,−c)
    double max_hard_violation(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const;     // all hard rows
    double max_defect(const Eigen::MatrixXd& dU, const Eigen::MatrixXd& Z) const;
    // φ(dU) of merit_backtracking: simulate from z_0, then J + soft penalties + mu_h · hard output violation.
    double merit(const Eigen::MatrixXd& dU, double mu_h) const;
    // Predicted reduction of φ by the QP step (qp built at the iterate, sol its solution), penalty mu_h:
    // the least-squares model decrease plus the output rows' penalties at the iterate minus those of the
    // linearised rows at the step.
    double predicted_merit_decrease(const RefQp& qp, const RefQpSolution& sol, double mu_h) const;
    // The largest multiplier of a hard output row in a QP solution (mu_h is kept above 1.1 times it).
    double largest_hard_multiplier(const RefQpSolution& sol) const;
    // Below this pred the line search cannot resolve a decrease of φ(0) = phi0: 1000·ε·phi0.
    double merit_resolution(double phi0) const;

    // Plans (absolute inputs) and input changes, relative to u_prev.
    Eigen::MatrixXd plan_to_du(const Eigen::MatrixXd& plan, const Eigen::VectorXd& u_prev) const;
    Eigen::MatrixXd du_to_plan(const Eigen::MatrixXd& dU, const Eigen::VectorXd& u_prev) const;
    // Stage by stage: a non-finite entry becomes the previous input (or the bound midpoint), then the
    // rate bounds relative to the previous input, then the hardware bounds (which win when both
    // cannot hold).
    Eigen::MatrixXd clamp_plan(const Eigen::MatrixXd& plan, const Eigen::VectorXd& u_prev) const;
    Eigen::MatrixXd shift_plan(const Eigen::MatrixXd& plan) const;
    bool has_plan() const { return have_plan_; }
    const Eigen::MatrixXd& plan() const { return plan_; }

private:
    Eigen::VectorXd up_of(const Eigen::VectorXd& z) const { return z.tail(nu_); }
    Eigen::MatrixXd start_plan(const Eigen::VectorXd& u_prev) const;
    void finish(RefResult& res, const Eigen::MatrixXd& plan, const Eigen::VectorXd& z0);
    void fallback(RefResult& res, RefStatus status, const Eigen::VectorXd& z0);
    void require_z0() const;

    Spec spec_;
    ReferenceModel model_;
    int N_ = 0, nx_ = 0, nf_ = 0, nu_ = 0, ny_ = 0, nz_ = 0;
    std::vector<int> fb_;
    std::vector<int> fb_pos_;  // output index -> position in fb (or -1)
    std::vector<Row> rows_;
    Eigen::VectorXd s_u_, s_y_;
    // weights and bounds (physical bounds; weights as in the spec)
    Eigen::VectorXd w_y_, w_u_, w_du_, uref_;
    double terminal_weight_ = 0;
    Eigen::VectorXd u_lo_, u_hi_, du_lo_, du_hi_, y_lo_, y_hi_;  // ±inf where the spec gives none
    Eigen::VectorXd zl_, zu_, Zl_, Zu_;                           // per output
    Eigen::MatrixXd yref_;                                        // (N+1) x NY

    Eigen::VectorXd z0_;
    bool have_z0_ = false;
    bool have_plan_ = false;
    Eigen::MatrixXd plan_;     // N x NU, the last returned plan
    Eigen::MatrixXd plan_z_;   // (N+1) x NZ, its prediction
    // RTI preparation
    bool prepared_ = false;
    Eigen::VectorXd rti_z0_;
    Eigen::MatrixXd rti_dU_, rti_Z_, rti_start_;
    RefQp rti_qp_;
};

}  // namespace nmpcgen
