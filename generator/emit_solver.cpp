#include "emit_solver.hpp"

#include "c_format.hpp"

namespace nmpcgen {

using kainjow::mustache::data;

namespace {

std::string int_list(const std::vector<int>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
    return s.empty() ? "0" : s;  // C forbids empty initialisers; a size-0 table never occurs (NF >= 0 guarded)
}

}  // namespace

void emit_solver(const ModelIR& m, const OcpIR& o, const EmitInfo& info, FileSet& out) {
    const Precision p = m.precision;
    data d = common_data(m, info);
    d.set("horizon", std::to_string(o.horizon));
    d.set("nf", std::to_string(o.nf));
    d.set("nz", std::to_string(o.nz));
    d.set("ng", std::to_string(o.ng));
    d.set("has_terminal", o.terminal_weight > 0 ? "1" : "0");
    d.set("v_kind", int_list(o.v_kind));
    d.set("v_index", int_list(o.v_index));
    std::string fb;
    for (int f : o.fb_output) fb += std::to_string(f) + ", ";
    d.set("fb_output", fb);  // the template appends the spare -1
    d.set("s_y", c_list(o.s_y, p));
    d.set("s_u", c_list(o.s_u, p));

    std::vector<int> kind, index, has_lower, has_upper, soft;
    std::vector<double> lower, upper_b, zl, zu, Zl, Zu;
    data rows{data::type::list};
    for (size_t g = 0; g < o.rows.size(); ++g) {
        const OcpRow& r = o.rows[g];
        kind.push_back(static_cast<int>(r.kind));
        index.push_back(r.index);
        has_lower.push_back(r.has_lower);
        has_upper.push_back(r.has_upper);
        soft.push_back(r.soft);
        lower.push_back(r.lower);
        upper_b.push_back(r.upper);
        zl.push_back(r.zl); zu.push_back(r.zu); Zl.push_back(r.Zl); Zu.push_back(r.Zu);
        data e;
        e.set("ROW_NAME", r.name);
        e.set("index", std::to_string(g));
        e.set("description", r.description);
        rows.push_back(e);
    }
    d.set("rows", rows);
    d.set("row_kind", int_list(kind));
    d.set("row_index", int_list(index));
    d.set("row_has_lower", int_list(has_lower));
    d.set("row_has_upper", int_list(has_upper));
    d.set("row_soft", int_list(soft));
    d.set("default_g_lower", c_list(lower, p));
    d.set("default_g_upper", c_list(upper_b, p));
    d.set("default_zl", c_list(zl, p));
    d.set("default_zu", c_list(zu, p));
    d.set("default_Zl", c_list(Zl, p));
    d.set("default_Zu", c_list(Zu, p));
    std::string yref;
    for (size_t i = 0; i < o.y_ref.size(); ++i)
        yref += "    {\n    " + c_list(o.y_ref[i], p) + "\n    }" + (i + 1 < o.y_ref.size() ? ",\n" : "");
    d.set("default_y_ref", yref);
    d.set("default_u_ref", c_list(o.u_ref, p));
    d.set("default_w_y", c_list(o.w_y, p));
    d.set("default_w_u", c_list(o.w_u, p));
    d.set("default_w_du", c_list(o.w_du, p));
    d.set("terminal_weight", c_literal(o.terminal_weight, p));
    const SolverOptions& so = o.options;
    d.set("rti", so.mode == SolverOptions::Mode::Rti ? "1" : "0");
    d.set("max_sqp_iterations", std::to_string(so.max_sqp_iterations));
    d.set("tol_stationarity", c_literal(so.tol_stationarity, p));
    d.set("tol_constraint", c_literal(so.tol_constraint, p));
    d.set("line_search", so.globalization == SolverOptions::Globalization::MeritBacktracking ? "1" : "0");
    d.set("max_line_search_steps", std::to_string(so.max_line_search_steps));
    d.set("regularization", c_literal(so.regularization, p));
    d.set("qp_max_iterations", std::to_string(so.qp_max_iterations));
    d.set("qp_tolerance", c_literal(so.qp_tolerance, p));
    d.set("qp_complementarity_tolerance", c_literal(so.qp_complementarity_tolerance, p));
    d.set("rti_input_step_limit", c_literal(so.rti_input_step_limit, p));
    d.set("qp_warm_start", so.qp_warm_start ? "1" : "0");
    d.set("jacobian_cache", so.jacobian_cache ? "1" : "0");

    // one of the two QP solvers, so that <name>_qp_solve exists once (docs/performance.md)
    d.set("qp_condensed", o.qp_condensed ? data::type::bool_true : data::type::bool_false);
    d.set("qp_method", o.qp_method);
    d.set("qp_active_set", o.qp_method == "active_set" ? data::type::bool_true : data::type::bool_false);
    d.set("qp_method_reason", o.qp_method_reason);
    // the heavy-row update of a Cholesky factor, shared by both QP methods (on the condensed unknowns or
    // on one stage's [du; dz])
    d.set("hh_dim", m.name_upper + (o.qp_condensed ? "_QP_NW" : "_QP_NM"));
    d.set("householder_update", render_template("householder_update.c.mustache", d));
    d.set("hessian_times", render_template("qp_hessian.c.mustache", d));
    out[m.name + "_qp.h"] = render_template("qp.h.mustache", d);
    if (o.qp_condensed) d.set("condensing", render_template("qp_condensing.c.mustache", d));
    const char* qp_template = o.qp_method == "active_set" ? "qp_active_set.c.mustache"
                              : o.qp_condensed           ? "qp_condensed.c.mustache"
                                                         : "qp.c.mustache";
    out[m.name + "_qp.c"] = render_template(qp_template, d);
    out[m.name + "_solver.h"] = render_template("solver.h.mustache", d);
    out[m.name + "_solver.c"] = render_template("solver.c.mustache", d);
}

}  // namespace nmpcgen
