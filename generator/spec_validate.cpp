#include "spec_validate.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

namespace nmpcgen {
namespace {

std::string idx(const std::string& base, size_t i) { return base + "[" + std::to_string(i) + "]"; }
std::string dims(int r, int c) { return std::to_string(r) + "x" + std::to_string(c); }
std::string num(double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.6g", x);
    return buf;
}

void check_matrix(const Matrix& m, int rows, int cols, const std::string& path, Diagnostics& d) {
    if (m.rows != rows || m.cols != cols)
        d.error(path, "expected " + dims(rows, cols) + ", got " + dims(m.rows, m.cols));
}

void check_vector(const std::vector<double>& v, size_t n, const std::string& path, Diagnostics& d) {
    if (v.size() != n)
        d.error(path, "expected " + std::to_string(n) + " entries, got " + std::to_string(v.size()));
}

void validate_signals(const std::vector<Signal>& sig, const std::string& key, std::set<std::string>& seen, Diagnostics& d) {
    if (sig.empty()) d.error(key, "at least one signal is required");
    for (size_t i = 0; i < sig.size(); ++i) {
        const std::string p = idx(key, i);
        if (!is_c_identifier(sig[i].name))
            d.error(p + ".name", "\"" + sig[i].name + "\" is not a valid name (letters, digits, underscore; not starting with a digit; at most 31 characters)");
        else {
            // generated macros are upper case (HCCI_U_DOI_FUEL), so names must differ in more than case
            std::string key = sig[i].name;
            for (char& c : key) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
            if (!seen.insert(key).second)
                d.error(p + ".name", "duplicate signal name \"" + sig[i].name + "\" (names must differ in more than letter case)");
        }
        if (sig[i].min > sig[i].max)
            d.error(p + ".range", "lower " + num(sig[i].min) + " > upper " + num(sig[i].max));
    }
}

int find_signal(const std::vector<Signal>& sig, const std::string& name) {
    for (size_t i = 0; i < sig.size(); ++i) if (sig[i].name == name) return static_cast<int>(i);
    return -1;
}

void validate_scaling(const Scaling& s, size_t n, const std::string& path, Diagnostics& d) {
    check_vector(s.offset, n, path + ".offset", d);
    check_vector(s.scale, n, path + ".scale", d);
    for (size_t i = 0; i < s.scale.size(); ++i)
        if (!(s.scale[i] > 0.0)) d.error(idx(path + ".scale", i), "scale must be > 0, got " + num(s.scale[i]));
}

void validate_mpc(Spec& s, Diagnostics& d) {
    Mpc& m = *s.mpc;
    if (m.horizon < 1 || m.horizon > 1000) d.error("mpc.horizon", "expected an integer in 1..1000, got " + std::to_string(m.horizon));
    if (m.terminal_weight < 0) d.error("mpc.terminal_weight", "must be >= 0, got " + num(m.terminal_weight));
    std::set<std::string> seen;
    for (size_t i = 0; i < m.outputs.size(); ++i) {
        MpcOutput& o = m.outputs[i];
        const std::string p = idx("mpc.outputs", i);
        o.index = find_signal(s.outputs, o.signal);
        if (o.index < 0) d.error(p + ".signal", "\"" + o.signal + "\" names no output signal");
        else if (!seen.insert(o.signal).second) d.error(p + ".signal", "output \"" + o.signal + "\" is listed twice");
        if (o.weight < 0) d.error(p + ".weight", "must be >= 0, got " + num(o.weight));
        if (o.weight > 0 && o.reference.empty()) o.reference = {0.0};
        if (!o.reference.empty() && o.reference.size() != 1 && static_cast<int>(o.reference.size()) != m.horizon + (m.terminal_weight > 0 ? 1 : 0))
            d.error(p + ".reference", "expected 1 value or one per stage (" + std::to_string(m.horizon + (m.terminal_weight > 0 ? 1 : 0)) + "), got " + std::to_string(o.reference.size()));
        if (o.lower && o.upper && *o.lower > *o.upper)
            d.error(p, "lower " + num(*o.lower) + " > upper " + num(*o.upper));
        if (o.soft && !o.lower && !o.upper) d.error(p + ".soft", "soft is set but the output has no bound");
        const double pen[4] = {o.zl, o.zu, o.Zl, o.Zu};
        const char* names[4] = {"zl", "zu", "Zl", "Zu"};
        for (int k = 0; k < 4; ++k) {
            if (pen[k] < 0) d.error(p + "." + names[k], "must be >= 0, got " + num(pen[k]));
            if (pen[k] != 0 && !o.soft) d.error(p + "." + names[k], "slack penalty given but the bound is not soft");
        }
        if (o.soft && o.Zl + o.Zu <= 0 && o.zl + o.zu <= 0)
            d.error(p, "a soft bound needs a positive slack penalty (zl/zu or Zl/Zu)");
        // the active-set QP method makes each soft slack an unknown with the cost 1/2 Z s^2 + z s: Z = 0
        // would leave its Hessian singular
        if (o.soft && m.solver.qp_method == SolverOptions::QpMethod::ActiveSet) {
            if (o.lower && !(o.Zl > 0)) d.error(p + ".Zl", "must be > 0 with mpc.solver.qp.method = active_set (a soft lower bound's slack needs a quadratic penalty), got " + num(o.Zl));
            if (o.upper && !(o.Zu > 0)) d.error(p + ".Zu", "must be > 0 with mpc.solver.qp.method = active_set (a soft upper bound's slack needs a quadratic penalty), got " + num(o.Zu));
        }
    }
    std::vector<int> listed(s.inputs.size(), 0);
    for (size_t i = 0; i < m.inputs.size(); ++i) {
        MpcInput& u = m.inputs[i];
        const std::string p = idx("mpc.inputs", i);
        u.index = find_signal(s.inputs, u.signal);
        if (u.index < 0) { d.error(p + ".signal", "\"" + u.signal + "\" names no input signal"); continue; }
        if (listed[u.index]++) d.error(p + ".signal", "input \"" + u.signal + "\" is listed twice");
        if (u.lower > u.upper) d.error(p, "lower " + num(u.lower) + " > upper " + num(u.upper));
        if (u.weight < 0) d.error(p + ".weight", "must be >= 0, got " + num(u.weight));
        if (u.rate_weight < 0) d.error(p + ".rate_weight", "must be >= 0, got " + num(u.rate_weight));
        if (u.rate_lower && u.rate_upper && *u.rate_lower > *u.rate_upper)
            d.error(p, "rate_lower " + num(*u.rate_lower) + " > rate_upper " + num(*u.rate_upper));
        if (u.rate_lower && *u.rate_lower > 0) d.error(p + ".rate_lower", "must be <= 0 so that holding the input is feasible");
        if (u.rate_upper && *u.rate_upper < 0) d.error(p + ".rate_upper", "must be >= 0 so that holding the input is feasible");
    }
    for (size_t k = 0; k < s.inputs.size(); ++k)
        if (!listed[k]) d.error("mpc.inputs", "input \"" + s.inputs[k].name + "\" has no entry (its hardware bounds are required)");
    const SolverOptions& so = m.solver;  // (qp_tolerance may be set to the float default below)
    if (so.max_sqp_iterations < 1 || so.max_sqp_iterations > 1000) d.error("mpc.solver.max_iterations", "expected 1..1000, got " + std::to_string(so.max_sqp_iterations));
    if (!(so.tol_stationarity > 0)) d.error("mpc.solver.tol_stationarity", "must be > 0");
    if (!(so.tol_constraint > 0)) d.error("mpc.solver.tol_constraint", "must be > 0");
    if (so.max_line_search_steps < 1 || so.max_line_search_steps > 50) d.error("mpc.solver.max_line_search_steps", "expected 1..50, got " + std::to_string(so.max_line_search_steps));
    if (so.regularization < 0) d.error("mpc.solver.regularization", "must be >= 0");
    if (!(so.rti_input_step_limit >= 0 && so.rti_input_step_limit <= 1))
        d.error("mpc.solver.rti_input_step_limit", "expected 0 (no limit) .. 1 (a fraction of each input's range), got " + num(so.rti_input_step_limit));
    if (so.qp_max_iterations < 1 || so.qp_max_iterations > 1000) d.error("mpc.solver.qp.max_iterations", "expected 1..1000, got " + std::to_string(so.qp_max_iterations));
    if (!(so.qp_tolerance > 0)) d.error("mpc.solver.qp.tolerance", "must be > 0");
    if (s.precision == Precision::Float) {
        // single precision resolves about 1e-7 relative; interior-point residuals stall above 1e-6. The
        // residuals are absolute, in the signals' units (an NVO of 200 CAD rounds at 1e-5), so the default
        // is 1e-4: at 1e-6, 11-49 % of the HCCI benchmark's float QPs end at the iteration limit
        // (docs/performance.md, "float builds")
        if (so.qp_tolerance_given && so.qp_tolerance < 1e-6)
            d.error("mpc.solver.qp.tolerance", num(so.qp_tolerance) + " is below what float arithmetic reaches (use >= 1e-6 with precision float)");
        else if (!so.qp_tolerance_given)
            m.solver.qp_tolerance = 1e-4;
        if (so.qp_complementarity_tolerance > 0 && so.qp_complementarity_tolerance < 1e-8)
            d.error("mpc.solver.qp.complementarity_tolerance",
                    num(so.qp_complementarity_tolerance) + " is below what float arithmetic reaches (use >= 1e-8 with precision float)");
    }
    // The interior point's error in a flat direction next to a bound is about mu / lambda: the
    // residual tolerance alone (1e-4 in float) left the HCCI RTI loop at mu = 1e-5, inputs off by up to
    // 0.3 of their range, and the loop lost the plant in 4 of 8 noise seeds (docs/performance.md,
    // "float builds"). mu has no rounding floor like the residuals, so its target is
    // min(qp.tolerance, qp.complementarity_tolerance), 1e-6 unless given.
    if (!(so.qp_complementarity_tolerance > 0)) d.error("mpc.solver.qp.complementarity_tolerance", "must be > 0");
}

}  // namespace

bool is_c_identifier(const std::string& s) {
    static const std::set<std::string> keywords = {
        "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum",
        "extern", "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return",
        "short", "signed", "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void",
        "volatile", "while", "class", "namespace", "template", "new", "delete", "this", "operator", "bool"};
    if (s.empty() || s.size() > 31) return false;
    if (!(std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_')) return false;
    for (char c : s) if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
    return !keywords.count(s);
}

bool validate_spec(Spec& s, Diagnostics& d) {
    const size_t before = d.count();
    if (s.format != "nmpcgen-spec") d.error("format", "expected \"nmpcgen-spec\", got \"" + s.format + "\"");
    if (s.version != 1) d.error("version", "this generator reads version 1, got " + std::to_string(s.version));
    if (!is_c_identifier(s.name))
        d.error("name", "\"" + s.name + "\" is not a C identifier (letters, digits, underscore; not starting with a digit; at most 31 characters; not a keyword)");

    std::set<std::string> seen;
    validate_signals(s.inputs, "inputs", seen, d);
    validate_signals(s.outputs, "outputs", seen, d);

    if (s.network_inputs.empty()) d.error("network.inputs", "at least one network input is required");
    std::vector<bool> input_used(s.inputs.size(), false);
    for (size_t i = 0; i < s.network_inputs.size(); ++i) {
        NetworkInput& ni = s.network_inputs[i];
        const bool is_in = ni.source == NetworkInput::Source::Input;
        ni.index = find_signal(is_in ? s.inputs : s.outputs, ni.signal);
        if (ni.index < 0)
            d.error(idx("network.inputs", i) + ".signal",
                    "\"" + ni.signal + "\" names no " + (is_in ? "input" : "output") + " signal");
        else if (is_in) input_used[ni.index] = true;
    }
    for (size_t k = 0; k < s.inputs.size(); ++k)
        if (!input_used[k]) d.error("inputs[" + std::to_string(k) + "]", "input \"" + s.inputs[k].name + "\" is not used by network.inputs, so it cannot act on the model");
    validate_scaling(s.input_scaling, s.network_inputs.size(), "network.input_scaling", d);
    validate_scaling(s.output_scaling, s.outputs.size(), "network.output_scaling", d);

    if (s.layers.empty()) d.error("network.layers", "at least one layer is required");
    int width = static_cast<int>(s.network_inputs.size());
    int n_lstm = 0, nx = 0;
    for (size_t i = 0; i < s.layers.size(); ++i) {
        const Layer& L = s.layers[i];
        const std::string p = idx("network.layers", i);
        if (L.kind == Layer::Kind::Dense) {
            if (L.weights.rows == 0) { d.error(p + ".weights", "empty layer (0 rows)"); continue; }
            check_matrix(L.weights, L.weights.rows, width, p + ".weights", d);
            check_vector(L.bias, static_cast<size_t>(L.weights.rows), p + ".bias", d);
            width = L.weights.rows;
        } else {
            ++n_lstm;
            if (L.units < 1) { d.error(p + ".units", "empty layer: units must be >= 1, got " + std::to_string(L.units)); continue; }
            check_matrix(L.input_weights, 4 * L.units, width, p + ".input_weights", d);
            check_matrix(L.recurrent_weights, 4 * L.units, L.units, p + ".recurrent_weights", d);
            check_vector(L.lstm_bias, static_cast<size_t>(4 * L.units), p + ".bias", d);
            std::vector<std::string> g = L.gate_order;
            std::sort(g.begin(), g.end());
            if (g != std::vector<std::string>{"cell", "forget", "input", "output"})
                d.error(p + ".gate_order", "expected a permutation of [\"input\", \"forget\", \"cell\", \"output\"]");
            width = L.units;
            nx += 2 * L.units;
        }
    }
    if (!s.layers.empty() && n_lstm == 0) d.error("network.layers", "at least one lstm layer is required (the model state is the LSTM cell and hidden states)");
    if (!s.layers.empty() && width != static_cast<int>(s.outputs.size()))
        d.error(idx("network.layers", s.layers.size() - 1), "last layer has " + std::to_string(width) + " outputs, the spec has " + std::to_string(s.outputs.size()) + " output signals");

    for (size_t t = 0; t < s.test_vectors.size(); ++t) {
        const TestVector& tv = s.test_vectors[t];
        const std::string p = idx("test_vectors", t);
        if (tv.inputs.empty()) d.error(p + ".inputs", "at least one step is required");
        if (tv.inputs.size() != tv.outputs.size())
            d.error(p + ".outputs", "expected " + std::to_string(tv.inputs.size()) + " rows (one per input row), got " + std::to_string(tv.outputs.size()));
        for (size_t k = 0; k < tv.inputs.size(); ++k) check_vector(tv.inputs[k], s.network_inputs.size(), idx(p + ".inputs", k), d);
        for (size_t k = 0; k < tv.outputs.size(); ++k) check_vector(tv.outputs[k], s.outputs.size(), idx(p + ".outputs", k), d);
        if (!tv.initial_state.empty()) check_vector(tv.initial_state, static_cast<size_t>(nx), p + ".initial_state", d);
        if (!(tv.tolerance > 0)) d.error(p + ".tolerance", "must be > 0, got " + num(tv.tolerance));
    }
    if (s.mpc) validate_mpc(s, d);
    return d.count() == before;
}

}  // namespace nmpcgen
