// The in-memory form of a spec file (format version 1), exactly as written by the user.
// Filled by spec_parse, checked by spec_validate; nothing here is derived.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace nmpcgen {

enum class Precision { Double, Float };

struct Signal {
    std::string name;
    std::string unit;
    double min = 0.0;  // nominal range, physical units
    double max = 0.0;
};

// One entry of the network input vector.
struct NetworkInput {
    enum class Source { Input, Output };  // manipulated input at cycle k / output of cycle k-1
    Source source = Source::Input;
    std::string signal;
    int index = -1;  // resolved position in spec.inputs or spec.outputs (set by validation)
};

struct Activation {
    enum class Kind { Linear, Tanh, Sigmoid, Relu, Elu, Softplus, HardSigmoid };
    Kind kind = Kind::Linear;
    double alpha = 1.0;   // elu: x < 0 -> alpha*(exp(x)-1)
    double slope = 0.2;   // hard_sigmoid: clamp(slope*x + offset, 0, 1)
    double offset = 0.5;
};

struct Matrix {
    int rows = 0, cols = 0;
    std::vector<double> data;  // row-major, rows*cols
    double at(int r, int c) const { return data[static_cast<size_t>(r) * cols + c]; }
};

struct Layer {
    enum class Kind { Dense, Lstm };
    Kind kind = Kind::Dense;
    // dense
    Matrix weights;            // out x in
    std::vector<double> bias;  // out
    Activation activation;
    // lstm
    int units = 0;
    Matrix input_weights;       // 4*units x in, gate blocks in gate_order
    Matrix recurrent_weights;   // 4*units x units
    std::vector<double> lstm_bias;  // 4*units
    std::vector<std::string> gate_order;  // permutation of input, forget, cell, output
    bool output_updated_hidden = true;    // y(k) uses h(k) (true) or h(k-1) (false)
};

struct Scaling {
    std::vector<double> offset, scale;
};

struct TestVector {
    std::string name;
    std::vector<std::vector<double>> inputs;   // T x n_network_inputs, physical units
    std::vector<std::vector<double>> outputs;  // T x n_outputs, physical units
    std::vector<double> initial_state;         // empty = zeros
    double tolerance = 1e-6;                   // max |relative| deviation, see docs/spec.md
};

// ---- MPC part (issue: NMPC solver) ----
struct MpcOutput {
    std::string signal;
    int index = -1;
    double weight = 0.0;          // tracking / minimisation weight on ((y - ref)/s_y)^2
    std::vector<double> reference;  // 1 value (all stages) or N values
    std::optional<double> lower, upper;  // physical units
    bool soft = false;
    double zl = 0.0, zu = 0.0, Zl = 0.0, Zu = 0.0;  // L1 / L2 slack penalties (normalised)
};

struct MpcInput {
    std::string signal;
    int index = -1;
    double weight = 0.0;       // on ((u - ref)/s_u)^2
    double reference = 0.0;
    double lower = 0.0, upper = 0.0;       // hardware bounds (required)
    double rate_weight = 0.0;  // on (du/s_u)^2
    std::optional<double> rate_lower, rate_upper;
};

struct SolverOptions {
    enum class Mode { Sqp, Rti };
    enum class Globalization { FixedStep, MeritBacktracking };
    enum class QpMethod { Auto, Riccati, Condensed, ActiveSet };
    Mode mode = Mode::Sqp;
    int max_sqp_iterations = 3;
    double tol_stationarity = 1e-6;
    double tol_constraint = 1e-6;
    Globalization globalization = Globalization::MeritBacktracking;
    int max_line_search_steps = 8;
    double regularization = 1e-8;
    QpMethod qp_method = QpMethod::Auto;
    int qp_max_iterations = 30;  // active_set: 2 x (sides + soft sides) unless given (see ocp_ir.cpp)
    bool qp_max_iterations_given = false;
    double qp_tolerance = 1e-8;  // float specs: 1e-4 unless given (see spec_validate)
    bool qp_tolerance_given = false;
    // the interior point stops when mu <= min(qp_tolerance, this) (see spec_validate)
    double qp_complementarity_tolerance = 1e-6;
    bool qp_warm_start = true;   // SQP iterations after the first start the QP from the previous multipliers
    bool jacobian_cache = true;  // model Jacobians through the cache of piecewise-linear blocks (opt.jacobian_cache)
    // RTI: the feedback moves each planned input by at most this fraction of its range from the plan it
    // was prepared at (0: no limit): the trust region of its one Gauss-Newton step, which with
    // merit_backtracking the acceptance test then shortens or rejects (docs/formulation.md)
    double rti_input_step_limit = 0.25;
    int rti_preparation_iterations = 0;  // RTI: SQP iterations of prepare() from the predicted state
};

// mpc.disturbance (offset-free MPC): an output-disturbance estimate d, updated every cycle from the
// measured minus the predicted outputs, d <- d + gain (y_meas - (y_model + d)), and added to the
// predicted outputs in the cost and the output rows (docs/formulation.md, "Offset-free tracking").
struct MpcDisturbance {
    std::string signal;
    int index = -1;     // output index (set by spec_validate)
    double gain = 0.0;  // filter gain in (0, 1]
};

struct Mpc {
    int horizon = 0;
    std::vector<MpcDisturbance> disturbance;  // empty: no estimate (d = 0)
    double terminal_weight = 0.0;  // multiplies the output weights for a terminal term on y_N
    std::vector<MpcOutput> outputs;
    std::vector<MpcInput> inputs;
    SolverOptions solver;
};

struct Spec {
    std::string format;
    int version = 0;
    std::string name;
    std::string description;
    Precision precision = Precision::Double;
    std::vector<Signal> inputs;   // manipulated inputs u
    std::vector<Signal> outputs;  // model outputs y
    std::vector<NetworkInput> network_inputs;
    Scaling input_scaling;   // x_n = (x - offset) / scale, per network input
    Scaling output_scaling;  // y = offset + scale * y_n, per output
    std::vector<Layer> layers;
    std::vector<TestVector> test_vectors;
    std::optional<Mpc> mpc;
    std::string hash;  // FNV-1a 64 of the canonical JSON (sorted keys), 16 hex digits; set by the parser
};

}  // namespace nmpcgen
