/* nmpc_python.cpp - part of the nmpcgen solver sources (bindings/), copied verbatim by nmpcgen generate --python.
 *
 * The Python module of one generated solver (pybind11, numpy arrays in and out): Solver (problem data,
 * options, solve / prepare / feedback, control, plan, stats) and Model (the observer, step, step_jac).
 * docs/bindings.md describes the API.
 *
 * Compiled through a generated <name>_python.cpp, which includes <name>_solver.h, defines
 * NMPC_PREFIXED / NMPC_PREFIXED_UPPER, includes nmpc_names.h and defines the spec's signal and row
 * names (NMPC_BINDING_INPUT_NAMES, _OUTPUT_NAMES, _ROW_NAMES: comma-separated string literals) before
 * it includes this file and calls nmpc_python_define(m) from its PYBIND11_MODULE.
 *
 * Memory: a Solver owns one nmpc_solver on the heap and never copies it. Arguments are converted to
 * C-contiguous arrays of nmpc_real (a copy only when they are not that already); results are new
 * arrays; y_ref, w_y, g_lower, ... and Model.x / y_prev are numpy views of the C struct (writes go
 * straight into it), options and stats are views as well.
 */
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#if !defined(NMPC_N) || !defined(NMPC_BINDING_ROW_NAMES)
#error "nmpc_python.cpp is compiled through a generated <name>_python.cpp, which defines the names"
#endif

// internal linkage: pybind11's types are hidden, and a visible struct may not hold them
namespace {

namespace py = pybind11;
using real = nmpc_real;
// forcecast: lists, ints and arrays of another dtype are converted; c_style: rows are contiguous
using arg_array = py::array_t<real, py::array::c_style | py::array::forcecast>;

const std::vector<std::string> kInputNames = {NMPC_BINDING_INPUT_NAMES};
const std::vector<std::string> kOutputNames = {NMPC_BINDING_OUTPUT_NAMES};
const std::vector<std::string> kRowNames = {NMPC_BINDING_ROW_NAMES};

std::string shape_text(const std::vector<py::ssize_t>& shape) {
    std::string s = "(";
    for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + (shape.size() == 1 ? ",)" : ")");
}

std::string shape_of(const arg_array& a) {
    std::vector<py::ssize_t> shape;
    for (py::ssize_t i = 0; i < a.ndim(); ++i) shape.push_back(a.shape(i));
    return shape_text(shape);
}

// The data of `a` when its shape is exactly `shape`; otherwise ValueError naming the argument.
const real* checked(const arg_array& a, const char* name, std::vector<py::ssize_t> shape) {
    bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
    for (size_t i = 0; ok && i < shape.size(); ++i) ok = a.shape(static_cast<py::ssize_t>(i)) == shape[i];
    if (!ok) throw py::value_error(std::string(name) + ": expected shape " + shape_text(shape) + ", got " + shape_of(a));
    return a.data();
}

py::array_t<real> new_array(std::vector<py::ssize_t> shape) { return py::array_t<real>(shape); }

// A writable numpy view of C memory owned by `owner` (which the view keeps alive).
py::array_t<real> view(real* data, std::vector<py::ssize_t> shape, py::handle owner) {
    return py::array_t<real>(shape, data, owner);
}

// An index given as an int (0-based) or as a name of `names`; `what` names the argument.
int index_of(const py::object& i, const std::vector<std::string>& names, const char* what) {
    if (py::isinstance<py::str>(i)) {
        const std::string n = i.cast<std::string>();
        for (size_t k = 0; k < names.size(); ++k)
            if (names[k] == n) return static_cast<int>(k);
        std::string valid;
        for (const auto& k : names) valid += (valid.empty() ? "" : ", ") + k;
        throw py::value_error(std::string(what) + ": unknown name '" + n + "'; valid: " + valid);
    }
    if (!py::isinstance<py::int_>(i))
        throw py::type_error(std::string(what) + ": expected an index (int) or a name (str), got " +
                             std::string(py::str(i.get_type().attr("__name__"))));
    const long k = i.cast<long>();
    if (k < 0 || k >= static_cast<long>(names.size()))
        throw py::value_error(std::string(what) + ": index " + std::to_string(k) + " outside 0.." +
                              std::to_string(names.size() - 1));
    return static_cast<int>(k);
}

struct Solver {
    std::unique_ptr<nmpc_solver> s{new nmpc_solver};
    Solver() { nmpc_solver_init(s.get()); }
};

struct Model {
    nmpc_model m;
    Model() { NMPC_PREFIXED(model_init)(&m); }
};

struct Plan {
    py::array_t<real> u, y, x;
};

// The module's contents (called from the generated PYBIND11_MODULE)
void nmpc_python_define(pybind11::module_& m) {

    m.attr("N") = NMPC_N;
    m.attr("NX") = NMPC_NX;
    m.attr("NU") = NMPC_NU;
    m.attr("NY") = NMPC_NY;
    m.attr("NV") = NMPC_NV;
    m.attr("NG") = NMPC_NG;
    m.attr("spec_hash") = NMPC_PREFIXED_UPPER(SPEC_HASH);
    m.attr("qp_method") = NMPC_PREFIXED_UPPER(QP_METHOD_NAME);
    m.attr("real") = NMPC_REAL_IS_FLOAT ? "float32" : "float64";
    m.attr("input_names") = py::tuple(py::cast(kInputNames));
    m.attr("output_names") = py::tuple(py::cast(kOutputNames));
    m.attr("row_names") = py::tuple(py::cast(kRowNames));

    py::enum_<nmpc_status>(m, "Status", "Status of a solve (nmpc_status of the C API)")
        .value("SUCCESS", NMPC_SUCCESS)
        .value("NAN_DETECTED", NMPC_NAN_DETECTED)
        .value("MAXITER", NMPC_MAXITER)
        .value("MINSTEP", NMPC_MINSTEP)
        .value("QP_FAILURE", NMPC_QP_FAILURE)
        .value("READY", NMPC_READY)
        .value("INFEASIBLE", NMPC_INFEASIBLE);
    m.def("status_string", [](int st) { return std::string(nmpc_status_string(st)); }, py::arg("status"),
          "The C API's name of a status code (\"UNKNOWN\" for any other value)");
    auto status_of = [](int st) { return static_cast<nmpc_status>(st); };

    py::class_<nmpc_options>(m, "Options", "The solver's options: a view of the C struct (writes take effect at the next solve)")
        .def_property("rti", [](const nmpc_options& o) { return o.rti != 0; }, [](nmpc_options& o, bool v) { o.rti = v; })
        .def_readwrite("max_sqp_iterations", &nmpc_options::max_sqp_iterations)
        .def_readwrite("tol_stationarity", &nmpc_options::tol_stationarity)
        .def_readwrite("tol_constraint", &nmpc_options::tol_constraint)
        .def_property("line_search", [](const nmpc_options& o) { return o.line_search != 0; },
                      [](nmpc_options& o, bool v) { o.line_search = v; })
        .def_readwrite("max_line_search_steps", &nmpc_options::max_line_search_steps)
        .def_readwrite("regularization", &nmpc_options::regularization)
        .def_readwrite("qp_max_iterations", &nmpc_options::qp_max_iterations)
        .def_readwrite("qp_tolerance", &nmpc_options::qp_tolerance)
        .def_readwrite("qp_complementarity_tolerance", &nmpc_options::qp_complementarity_tolerance)
        .def_property("qp_warm_start", [](const nmpc_options& o) { return o.qp_warm_start != 0; },
                      [](nmpc_options& o, bool v) { o.qp_warm_start = v; })
        .def_property("warm_start", [](const nmpc_options& o) { return o.warm_start != 0; },
                      [](nmpc_options& o, bool v) { o.warm_start = v; })
        .def_readwrite("rti_input_step_limit", &nmpc_options::rti_input_step_limit)
        .def_readwrite("rti_preparation_iterations", &nmpc_options::rti_preparation_iterations)
        .def_property("jacobian_cache", [](const nmpc_options& o) { return o.jacobian_cache != 0; },
                      [](nmpc_options& o, bool v) { o.jacobian_cache = v; });

    py::class_<nmpc_stats>(m, "Stats", "Statistics of the last solve or feedback: a view of the C struct")
        .def_property_readonly("status", [status_of](const nmpc_stats& st) { return status_of(st.status); })
        .def_property_readonly("status_string", [](const nmpc_stats& st) { return std::string(nmpc_status_string(st.status)); })
        .def_readonly("sqp_iterations", &nmpc_stats::sqp_iterations)
        .def_readonly("qp_iterations", &nmpc_stats::qp_iterations)
        .def_readonly("qp_iterations_max", &nmpc_stats::qp_iterations_max)
        .def_readonly("line_search_steps", &nmpc_stats::line_search_steps)
        .def_readonly("qp_status", &nmpc_stats::qp_status)
        .def_readonly("kkt_stationarity", &nmpc_stats::kkt_stationarity)
        .def_readonly("kkt_constraint", &nmpc_stats::kkt_constraint)
        .def_readonly("defect", &nmpc_stats::defect)
        .def_readonly("cost", &nmpc_stats::cost)
        .def_readonly("time_total", &nmpc_stats::time_total)
        .def_readonly("time_linearize", &nmpc_stats::time_linearize)
        .def_readonly("time_qp", &nmpc_stats::time_qp)
        .def_readonly("time_line_search", &nmpc_stats::time_line_search)
        .def_readonly("time_feedback", &nmpc_stats::time_feedback);

    py::class_<Plan>(m, "Plan", "Predicted trajectories: u (N, NU), y (N, NY), x (N+1, NX)")
        .def_readonly("u", &Plan::u)
        .def_readonly("y", &Plan::y)
        .def_readonly("x", &Plan::x);

    // views of the problem data: numpy arrays over the C struct, alive as long as the view
    auto data_view = [](std::vector<py::ssize_t> shape, real* (*field)(nmpc_solver*)) {
        return [shape, field](py::object self) { return view(field(self.cast<Solver&>().s.get()), shape, self); };
    };
    using S = nmpc_solver;
    py::class_<Solver>(m, "Solver", "The generated NMPC solver (nmpc_solver of the C API), initialised with the spec's defaults")
        .def(py::init<>())
        .def("reset", [](Solver& s) { nmpc_solver_init(s.s.get()); }, "Back to the spec's defaults; the plan is dropped")
        .def("set_initial_state",
             [](Solver& s, const arg_array& x, const arg_array& y_prev, const arg_array& u_prev) {
                 const real* px = checked(x, "x", {NMPC_NX});
                 const real* py_ = checked(y_prev, "y_prev", {NMPC_NY});
                 const real* pu = checked(u_prev, "u_prev", {NMPC_NU});
                 nmpc_solver_set_initial_state(s.s.get(), px, py_, pu);
             },
             py::arg("x"), py::arg("y_prev"), py::arg("u_prev"),
             "z_0 of this cycle: the observer's state x (NX,), the last measured outputs (NY,), the last applied inputs (NU,)")
        .def("set_reference",
             [](Solver& s, const arg_array& y_ref, py::object stage) {
                 if (!stage.is_none()) {
                     if (!py::isinstance<py::int_>(stage))
                         throw py::type_error("stage: expected an int, got " + std::string(py::str(stage.get_type().attr("__name__"))));
                     const long k = stage.cast<long>();
                     if (k < 0 || k > NMPC_N)
                         throw py::value_error("stage: " + std::to_string(k) + " outside 0.." + std::to_string(NMPC_N));
                     nmpc_solver_set_reference(s.s.get(), static_cast<int>(k), checked(y_ref, "y_ref", {NMPC_NY}));
                 } else if (y_ref.ndim() == 2) {
                     const real* p = checked(y_ref, "y_ref", {NMPC_N + 1, NMPC_NY});
                     for (int k = 0; k <= NMPC_N; ++k) nmpc_solver_set_reference(s.s.get(), k, p + k * NMPC_NY);
                 } else {
                     nmpc_solver_set_reference_all(s.s.get(), checked(y_ref, "y_ref", {NMPC_NY}));
                 }
             },
             py::arg("y_ref"), py::arg("stage") = py::none(),
             "Output references (physical units): (NY,) for every stage, or for one stage 0..N; (N+1, NY) stage by stage")
        .def("set_input_reference",
             [](Solver& s, const arg_array& u_ref) { nmpc_solver_set_input_reference(s.s.get(), checked(u_ref, "u_ref", {NMPC_NU})); },
             py::arg("u_ref"))
        .def("set_output_weight",
             [](Solver& s, py::object output, real w) {
                 const int i = index_of(output, kOutputNames, "output");
                 if (nmpc_solver_set_output_weight(s.s.get(), i, w) != 0) throw py::value_error("w: the solver refused " + std::to_string(w));
             },
             py::arg("output"), py::arg("w"), "Weight of an output (index or name) on its normalised error")
        .def("set_input_weight",
             [](Solver& s, py::object input, real w, real w_rate) {
                 const int i = index_of(input, kInputNames, "input");
                 if (nmpc_solver_set_input_weight(s.s.get(), i, w, w_rate) != 0) throw py::value_error("w: the solver refused the weights");
             },
             py::arg("input"), py::arg("w"), py::arg("w_rate"), "Weights of an input (index or name) and of its rate")
        .def("set_row_bounds",
             [](Solver& s, py::object row, real lower, real upper) {
                 const int g = index_of(row, kRowNames, "row");
                 /* the row is valid: the solver refuses only lower > upper (or a NaN) */
                 if (nmpc_solver_set_row_bounds(s.s.get(), g, lower, upper) != 0)
                     throw py::value_error("lower, upper: lower " + std::to_string(lower) + " > upper " + std::to_string(upper));
             },
             py::arg("row"), py::arg("lower"), py::arg("upper"),
             "Bounds of a constraint row (index or name of row_names), physical units; a side the spec does not have is ignored")
        .def("solve", [status_of](Solver& s) { return status_of(nmpc_solver_solve(s.s.get())); }, "Full SQP; the plan is always safe to apply")
        .def("prepare", [status_of](Solver& s) { return status_of(nmpc_solver_prepare(s.s.get())); }, "RTI: shift and linearise, before the measurement")
        .def("feedback", [status_of](Solver& s) { return status_of(nmpc_solver_feedback(s.s.get())); }, "RTI: one QP with the measured z_0")
        .def_property_readonly("control",
                               [](const Solver& s) {
                                   py::array_t<real> u = new_array({NMPC_NU});
                                   nmpc_solver_get_control(s.s.get(), u.mutable_data());
                                   return u;
                               },
                               "The input to apply now, (NU,)")
        .def_property_readonly("plan",
                               [](const Solver& s) {
                                   Plan p{new_array({NMPC_N, NMPC_NU}), new_array({NMPC_N, NMPC_NY}), new_array({NMPC_N + 1, NMPC_NX})};
                                   nmpc_solver_get_plan(s.s.get(), reinterpret_cast<real(*)[NMPC_NU]>(p.u.mutable_data()),
                                                        reinterpret_cast<real(*)[NMPC_NY]>(p.y.mutable_data()),
                                                        reinterpret_cast<real(*)[NMPC_NX]>(p.x.mutable_data()));
                                   return p;
                               },
                               "Predicted trajectories of the returned plan (after an RTI feedback, y and x cost N model steps)")
        .def_property_readonly("stats", [](Solver& s) -> nmpc_stats& { return s.s->stats; }, py::return_value_policy::reference_internal)
        .def_property_readonly("options", [](Solver& s) -> nmpc_options& { return s.s->opt; }, py::return_value_policy::reference_internal)
        .def_property("terminal_weight", [](const Solver& s) { return s.s->terminal_weight; },
                      [](Solver& s, real w) { s.s->terminal_weight = w; })
        .def_property_readonly("y_ref", data_view({NMPC_N + 1, NMPC_NY}, [](S* s) { return &s->y_ref[0][0]; }), "view (N+1, NY)")
        .def_property_readonly("u_ref", data_view({NMPC_NU}, [](S* s) { return s->u_ref; }), "view (NU,)")
        .def_property_readonly("w_y", data_view({NMPC_NY}, [](S* s) { return s->w_y; }), "view (NY,)")
        .def_property_readonly("w_u", data_view({NMPC_NU}, [](S* s) { return s->w_u; }), "view (NU,)")
        .def_property_readonly("w_du", data_view({NMPC_NU}, [](S* s) { return s->w_du; }), "view (NU,)")
        .def_property_readonly("g_lower", data_view({NMPC_NG}, [](S* s) { return s->g_lower; }), "view (NG,) of the row lower bounds")
        .def_property_readonly("g_upper", data_view({NMPC_NG}, [](S* s) { return s->g_upper; }), "view (NG,) of the row upper bounds")
        .def_property_readonly_static("size_bytes", [](py::object) { return sizeof(nmpc_solver); });

    py::class_<Model>(m, "Model", "The network model and its observer (nmpc_model of the C API), initialised by model_init")
        .def(py::init<>())
        .def("reset", [](Model& md) { NMPC_PREFIXED(model_init)(&md.m); }, "x = 0, y_prev = the training mean")
        .def_property_readonly("x", [](py::object self) { return view(self.cast<Model&>().m.x, {NMPC_NX}, self); }, "view (NX,) of the observer's state")
        .def_property_readonly("y_prev", [](py::object self) { return view(self.cast<Model&>().m.y_prev, {NMPC_NY}, self); },
                               "view (NY,) of the last measured outputs")
        .def("observe",
             [](Model& md, const arg_array& u_applied, const arg_array& y_measured) {
                 const real* pu = checked(u_applied, "u_applied", {NMPC_NU});
                 const real* py_ = checked(y_measured, "y_measured", {NMPC_NY});
                 py::array_t<real> y_pred = new_array({NMPC_NY});
                 NMPC_PREFIXED(model_observe)(&md.m, pu, py_, y_pred.mutable_data());
                 return y_pred;
             },
             py::arg("u_applied"), py::arg("y_measured"), "Observer update of this cycle; returns the model's prediction of y_measured")
        .def("warmup",
             [](Model& md, const arg_array& u, const arg_array& y) {
                 if (u.ndim() != 2 || u.shape(1) != NMPC_NU)
                     throw py::value_error("u: expected shape (n, " + std::to_string(NMPC_NU) + "), got " + shape_of(u));
                 const py::ssize_t n = u.shape(0);
                 const real* pu = checked(u, "u", {n, NMPC_NU});
                 const real* py_ = checked(y, "y", {n, NMPC_NY});
                 NMPC_PREFIXED(model_warmup)(&md.m, static_cast<int>(n), reinterpret_cast<const real(*)[NMPC_NU]>(pu),
                                             reinterpret_cast<const real(*)[NMPC_NY]>(py_));
             },
             py::arg("u"), py::arg("y"), "init, then observe n past cycles: u (n, NU) applied, y (n, NY) measured, oldest first")
        .def_static("network_input",
                    [](const arg_array& u, const arg_array& y_prev) {
                        const real* pu = checked(u, "u", {NMPC_NU});
                        const real* py_ = checked(y_prev, "y_prev", {NMPC_NY});
                        py::array_t<real> v = new_array({NMPC_NV});
                        NMPC_PREFIXED(model_network_input)(pu, py_, v.mutable_data());
                        return v;
                    },
                    py::arg("u"), py::arg("y_prev"), "The network input v (NV,) from u(k) and y(k-1)")
        .def_static("step",
                    [](const arg_array& x, const arg_array& v) {
                        const real* px = checked(x, "x", {NMPC_NX});
                        const real* pv = checked(v, "v", {NMPC_NV});
                        py::array_t<real> xn = new_array({NMPC_NX}), y = new_array({NMPC_NY});
                        NMPC_PREFIXED(model_step)(px, pv, xn.mutable_data(), y.mutable_data());
                        return py::make_tuple(xn, y);
                    },
                    py::arg("x"), py::arg("v"), "One cycle: returns (x_next (NX,), y (NY,))")
        .def_static("step_jac",
                    [](const arg_array& x, const arg_array& v) {
                        const real* px = checked(x, "x", {NMPC_NX});
                        const real* pv = checked(v, "v", {NMPC_NV});
                        py::array_t<real> xn = new_array({NMPC_NX}), y = new_array({NMPC_NY});
                        py::array_t<real> A = new_array({NMPC_NX, NMPC_NX}), B = new_array({NMPC_NX, NMPC_NV});
                        py::array_t<real> C = new_array({NMPC_NY, NMPC_NX}), D = new_array({NMPC_NY, NMPC_NV});
                        NMPC_PREFIXED(model_step_jac)(px, pv, xn.mutable_data(), y.mutable_data(),
                                                      reinterpret_cast<real(*)[NMPC_NX]>(A.mutable_data()),
                                                      reinterpret_cast<real(*)[NMPC_NV]>(B.mutable_data()),
                                                      reinterpret_cast<real(*)[NMPC_NX]>(C.mutable_data()),
                                                      reinterpret_cast<real(*)[NMPC_NV]>(D.mutable_data()));
                        return py::make_tuple(xn, y, A, B, C, D);
                    },
                    py::arg("x"), py::arg("v"),
                    "One cycle with the exact Jacobians: (x_next, y, A = dx_next/dx, B = dx_next/dv, C = dy/dx, D = dy/dv)");
}

}  // namespace
