#include "emit_solver.hpp"

#include <cctype>

#include "c_format.hpp"
#include "templates.hpp"

namespace nmpcgen {

using kainjow::mustache::data;

namespace {

std::string int_list(const std::vector<int>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
    return s;
}

const char* row_kind_macro(OcpRow::Kind k) {
    switch (k) {
        case OcpRow::Kind::Input: return "NMPC_ROW_INPUT";
        case OcpRow::Kind::Rate: return "NMPC_ROW_RATE";
        case OcpRow::Kind::Output: return "NMPC_ROW_OUTPUT";
    }
    return "NMPC_ROW_INPUT";
}

const char* qp_method_macro(const std::string& method) {
    if (method == "active_set") return "NMPC_QP_ACTIVE_SET";
    if (method == "condensed") return "NMPC_QP_CONDENSED";
    return "NMPC_QP_RICCATI";
}

data dims_of(const OcpIR& o) {
    data d;
    d.set("n", std::to_string(o.horizon));
    d.set("nf", std::to_string(o.nf));
    d.set("nz", std::to_string(o.nz));
    d.set("ng", std::to_string(o.ng));
    d.set("has_terminal", o.terminal_weight > 0 ? "1" : "0");
    return d;
}

data qp_of(const OcpIR& o) {
    data d;
    d.set("method_name", o.qp_method);
    d.set("method_macro", qp_method_macro(o.qp_method));
    d.set("reason", o.qp_method_reason);
    return d;
}

data rows_of(const OcpIR& o) {
    data rows{data::type::list};
    for (size_t g = 0; g < o.rows.size(); ++g) {
        data e;
        e.set("row_name", o.rows[g].name);
        e.set("index", std::to_string(g));
        e.set("description", o.rows[g].description);
        rows.push_back(e);
    }
    return rows;
}

// The constant tables nmpc_sqp.c reads (its header comment lists them).
data tables_of(const OcpIR& o, Precision p) {
    data d;
    d.set("v_kind", int_list(o.v_kind));
    d.set("v_index", int_list(o.v_index));
    std::vector<int> fb = o.fb_output;
    fb.push_back(-1);  // the spare entry
    d.set("fb_output", int_list(fb));
    d.set("s_y", c_csv(o.s_y, p));
    d.set("s_u", c_csv(o.s_u, p));
    std::vector<int> index, has_lower, has_upper, soft;
    std::string kinds;
    std::vector<double> lower, upper, zl, zu, Zl, Zu;
    for (const OcpRow& r : o.rows) {
        kinds += (kinds.empty() ? "" : ", ") + std::string(row_kind_macro(r.kind));
        index.push_back(r.index);
        has_lower.push_back(r.has_lower);
        has_upper.push_back(r.has_upper);
        soft.push_back(r.soft);
        lower.push_back(r.lower);
        upper.push_back(r.upper);
        zl.push_back(r.zl);
        zu.push_back(r.zu);
        Zl.push_back(r.Zl);
        Zu.push_back(r.Zu);
    }
    d.set("row_kind", kinds);
    d.set("row_index", int_list(index));
    d.set("row_has_lower", int_list(has_lower));
    d.set("row_has_upper", int_list(has_upper));
    d.set("row_soft", int_list(soft));
    d.set("g_lower", c_csv(lower, p));
    d.set("g_upper", c_csv(upper, p));
    d.set("zl", c_csv(zl, p));
    d.set("zu", c_csv(zu, p));
    d.set("Zl", c_csv(Zl, p));
    d.set("Zu", c_csv(Zu, p));
    std::string yref;
    for (size_t i = 0; i < o.y_ref.size(); ++i)
        yref += std::string(i ? ",\n" : "") + "    { " + c_csv(o.y_ref[i], p) + " }";
    d.set("y_ref", yref);
    d.set("u_ref", c_csv(o.u_ref, p));
    d.set("w_y", c_csv(o.w_y, p));
    d.set("w_u", c_csv(o.w_u, p));
    d.set("w_du", c_csv(o.w_du, p));
    d.set("dist_gain", c_csv(o.dist_gain, p));
    return d;
}

data options_of(const OcpIR& o, Precision p) {
    const SolverOptions& so = o.options;
    data d;
    d.set("terminal_weight", c_literal(o.terminal_weight, p));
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
    d.set("rti_preparation_iterations", std::to_string(so.rti_preparation_iterations));
    d.set("qp_warm_start", so.qp_warm_start ? "1" : "0");
    d.set("jacobian_cache", so.jacobian_cache ? "1" : "0");
    return d;
}

}  // namespace

void emit_solver(const ModelIR& m, const OcpIR& o, const EmitInfo& info, const BindingOptions& bindings, FileSet& out) {
    const Precision p = m.precision;
    data d = common_data(m, info);
    d.set("python", bindings.python);
    d.set("mex", bindings.mex);
    d.set("dims", dims_of(o));
    d.set("qp", qp_of(o));
    d.set("rows", rows_of(o));
    d.set("tables", tables_of(o, p));
    d.set("options", options_of(o, p));
    out[m.name + "_config.h"] = render_template("config.h.mustache", d);
    out[m.name + "_qp.h"] = render_template("qp.h.mustache", d);
    out[m.name + "_qp.c"] = render_template("qp.c.mustache", d);
    out[m.name + "_solver.h"] = render_template("solver.h.mustache", d);
    out[m.name + "_solver.c"] = render_template("solver.c.mustache", d);
    out[m.name + "_example.c"] = render_template("example.c.mustache", d);
    out["README.md"] = render_template_standalone("README.md.mustache", d);
    for (const auto& [file, text] : algorithm_sources()) out[file] = text;
}

namespace {

// "a", "b", "c": the initialiser of a C string array
std::string string_list(const std::vector<std::string>& names) {
    std::string s;
    for (size_t i = 0; i < names.size(); ++i) s += (i ? ", \"" : "\"") + names[i] + "\"";
    return s;
}

}  // namespace

void emit_bindings(const ModelIR& m, const OcpIR& o, const EmitInfo& info, const BindingOptions& opt, FileSet& out) {
    if (!opt.python && !opt.mex) return;
    std::vector<std::string> inputs, outputs, rows;
    for (const Signal& s : m.inputs) inputs.push_back(s.name);
    for (const Signal& s : m.outputs) outputs.push_back(s.name);
    for (const OcpRow& r : o.rows) {
        std::string n = r.name;  // the macro suffix, lower case: "y_imep", "du_nvo"
        for (char& c : n) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        rows.push_back(n);
    }
    data d = common_data(m, info);
    data b;
    b.set("input_names", string_list(inputs));
    b.set("output_names", string_list(outputs));
    b.set("row_names", string_list(rows));
    d.set("binding", b);
    if (opt.python) {
        out[m.name + "_python.cpp"] = render_template("python.cpp.mustache", d);
        out["nmpc_python.cpp"] = binding_sources().at("nmpc_python.cpp");
    }
    if (opt.mex) {
        out[m.name + "_mex.c"] = render_template("mex.c.mustache", d);
        out["nmpc_mex.c"] = binding_sources().at("nmpc_mex.c");
    }
}

std::vector<std::string> compiled_sources(const std::string& name, bool has_solver) {
    if (!has_solver) return {name + "_model.c"};
    return {name + "_model.c", name + "_qp.c", name + "_solver.c"};
}

}  // namespace nmpcgen
