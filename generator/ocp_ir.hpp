// Stage 3 of the pipeline (MPC part): the spec's mpc section lowered to the augmented OCP of
// docs/formulation.md: fed-back outputs, normalisation, constraint rows in their fixed order, defaults.
#pragma once

#include <string>
#include <vector>

#include "model_ir.hpp"
#include "spec.hpp"

namespace nmpcgen {

struct OcpRow {
    enum class Kind { Input = 0, Rate = 1, Output = 2 };
    Kind kind = Kind::Input;
    int index = 0;  // input or output index
    bool has_lower = false, has_upper = false, soft = false;
    double lower = 0, upper = 0;  // physical units (0 where the side does not exist)
    double zl = 0, zu = 0, Zl = 0, Zu = 0;
    std::string name;         // macro suffix, e.g. "Y_IMEP"
    std::string description;  // for comments
};

struct OcpIR {
    int horizon = 0, nf = 0, nz = 0, ng = 0;
    std::vector<int> fb_output;               // output index of each fed-back entry
    std::vector<int> v_kind, v_index;         // per network input: 0 = u[index], 1 = yf[index]
    std::vector<double> s_y, s_u;             // normalisation
    std::vector<OcpRow> rows;
    std::vector<std::vector<double>> y_ref;   // (N+1) x NY defaults
    std::vector<double> u_ref, w_y, w_u, w_du;
    double terminal_weight = 0;
    std::vector<double> dist_gain;            // per output: mpc.disturbance's gain, 0 where none
    SolverOptions options;
    // The QP method the generated code uses (mpc.solver.qp.method; "auto" decided from the sizes, see
    // kCondensedMaxUnknowns) and why, for the generated files' comments.
    bool qp_condensed = false;   // the states are eliminated (methods "condensed" and "active_set")
    std::string qp_method = "riccati";  // riccati | condensed | active_set: the QP solver emitted
    std::string qp_method_reason;
};

// "auto" condenses when the condensed QP has at most this many unknowns (N * NU), and then solves it by
// the active set unless a soft bound lacks the quadratic penalty it needs (then the condensed interior
// point). Measured on the HCCI structure (NZ = 13, NU = 3, NG = 7; docs/performance.md): the condensed
// interior point is 3.5x faster per QP than the Riccati path at N = 3, 1.7x at N = 10, equal at about
// N = 15 (45 unknowns); the active set is 2.5-3.3x faster than the condensed interior point from N = 3
// to N = 20. The cost of both grows like N^3, the Riccati path's like N: 40 keeps the dense methods where
// they clearly win.
constexpr int kCondensedMaxUnknowns = 40;

OcpIR build_ocp_ir(const Spec& validated_spec, const ModelIR& model);

}  // namespace nmpcgen
