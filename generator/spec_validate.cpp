#include "spec_validate.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>

#include "ocp_ir.hpp"

namespace nmpcgen {
namespace {

std::string idx(const std::string& base, size_t i) { return base + "[" + std::to_string(i) + "]"; }
std::string dims(int r, int c) { return std::to_string(r) + "x" + std::to_string(c); }
std::string num(double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.6g", x);
    return buf;
}

// cols < 0: the width of the layer before is unknown (it was refused), so only the rows are compared.
void check_matrix(const Matrix& m, int rows, int cols, const std::string& path, Diagnostics& d) {
    if (cols < 0) cols = m.cols;
    if (m.rows != rows || m.cols != cols)
        d.error(path, "expected " + dims(rows, cols) + ", got " + dims(m.rows, m.cols));
}

void check_vector(const std::vector<double>& v, size_t n, const std::string& path, Diagnostics& d) {
    if (v.size() != n)
        d.error(path, "expected " + std::to_string(n) + " entries, got " + std::to_string(v.size()));
}

std::string upper(std::string s) {
    for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    return s;
}

// A generated identifier made from `name` that would be reserved (C: an underscore and a capital letter
// first; C++, which the generated code also compiles as: "__" anywhere), or "" when none is.
std::string reserved_example(const std::string& name, const std::string& spec_name, bool is_spec_name) {
    if (is_spec_name) {
        if (name.back() == '_') return name + "_model_step";
        if (name[0] == '_' || name.find("__") != std::string::npos) return upper(name) + "_NX";
        return "";
    }
    if (name[0] == '_' || name.find("__") != std::string::npos) return upper(spec_name) + "_U_" + upper(name);
    return "";
}

// The largest magnitude a generated constant may have, and the smallest normal number, in the precision.
double largest(Precision p) {
    return p == Precision::Float ? static_cast<double>(std::numeric_limits<float>::max()) : std::numeric_limits<double>::max();
}
double smallest_normal(Precision p) {
    return p == Precision::Float ? static_cast<double>(std::numeric_limits<float>::min()) : std::numeric_limits<double>::min();
}
const char* precision_name(Precision p) { return p == Precision::Float ? "float" : "double"; }

// Every number copied into the generated code must be a finite constant of the precision ("inf" is no
// C literal). `hint` is appended to the message.
void check_emitted(double x, const std::string& path, Precision p, Diagnostics& d, const std::string& hint = "") {
    if (std::abs(x) > largest(p))
        d.error(path, num(x) + " is outside the range of " + precision_name(p) + " (largest " + num(largest(p)) + ")" + hint);
}
void check_emitted(const std::vector<double>& v, const std::string& path, Precision p, Diagnostics& d) {
    for (size_t i = 0; i < v.size(); ++i) check_emitted(v[i], idx(path, i), p, d);
}
void check_emitted(const Matrix& m, const std::string& path, Precision p, Diagnostics& d) {
    for (int r = 0; r < m.rows; ++r)
        for (int c = 0; c < m.cols; ++c) check_emitted(m.at(r, c), idx(idx(path + ".data", static_cast<size_t>(r)), static_cast<size_t>(c)), p, d);
}
// A positive quantity the generated code divides by or compares with: a normal number of the precision.
void check_positive_emitted(double x, const std::string& path, Precision p, Diagnostics& d) {
    if (x > 0 && x < smallest_normal(p))
        d.error(path, num(x) + " is below the smallest normal " + precision_name(p) + " (" + num(smallest_normal(p)) + ")");
    check_emitted(x, path, p, d);
}

// Free text copied into comments of the generated code: printable ASCII that cannot end the comment,
// open another, splice lines (a backslash, or the trigraph ??/) or form any trigraph.
bool is_comment_safe(const std::string& s, std::string& why) {
    for (unsigned char c : s)
        if (c < 0x20 || c > 0x7e) {
            why = c == '\n' || c == '\r' ? "a line break" : "a character outside printable ASCII";
            return false;
        }
    for (const char* bad : {"*/", "/*", "\\", "??"})
        if (s.find(bad) != std::string::npos) {
            why = "\"" + std::string(bad) + "\"";
            return false;
        }
    return true;
}

constexpr size_t kMaxUnitLength = 64;

void validate_signals(const std::vector<Signal>& sig, const std::string& key, std::set<std::string>& seen,
                      const std::string& spec_name, Diagnostics& d) {
    if (sig.empty()) d.error(key, "at least one signal is required");
    if (sig.size() > kMaxSignals) d.error(key, "at most " + std::to_string(kMaxSignals) + " signals, got " + std::to_string(sig.size()));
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
        if (is_c_identifier(sig[i].name) && !reserved_example(sig[i].name, spec_name, false).empty())
            d.error(p + ".name", "\"" + sig[i].name + "\" would make reserved identifiers in the generated code (" +
                                     reserved_example(sig[i].name, spec_name, false) +
                                     "): a signal name must not start with an underscore or contain \"__\"");
        std::string why;
        if (!is_comment_safe(sig[i].unit, why))
            d.error(p + ".unit", "contains " + why + "; a unit is copied into comments of the generated code, so it must be printable "
                                 "ASCII without \"/*\", \"*/\", \"\\\" or \"??\"");
        else if (sig[i].unit.size() > kMaxUnitLength)
            d.error(p + ".unit", "at most " + std::to_string(kMaxUnitLength) + " characters, got " + std::to_string(sig[i].unit.size()));
        if (sig[i].min > sig[i].max)
            d.error(p + ".range", "lower " + num(sig[i].min) + " > upper " + num(sig[i].max));
    }
}

int find_signal(const std::vector<Signal>& sig, const std::string& name) {
    for (size_t i = 0; i < sig.size(); ++i) if (sig[i].name == name) return static_cast<int>(i);
    return -1;
}

void validate_scaling(const Scaling& s, size_t n, const std::string& path, Precision p, Diagnostics& d) {
    check_vector(s.offset, n, path + ".offset", d);
    check_vector(s.scale, n, path + ".scale", d);
    check_emitted(s.offset, path + ".offset", p, d);
    // the generated code holds each scale and (for the inputs) its inverse: both normal numbers
    const double lo = smallest_normal(p), hi = 1.0 / smallest_normal(p);
    for (size_t i = 0; i < s.scale.size(); ++i) {
        if (!(s.scale[i] > 0.0)) d.error(idx(path + ".scale", i), "scale must be > 0, got " + num(s.scale[i]));
        else if (s.scale[i] < lo || s.scale[i] > hi)
            d.error(idx(path + ".scale", i), num(s.scale[i]) + " is outside " + num(lo) + " .. " + num(hi) + ", where a scale and its inverse are both normal " +
                                                 precision_name(p) + " numbers");
    }
}

// The generated QP's largest arrays, from upper bounds of its sizes (states z = [x; fed-back outputs; u],
// at most 2 NU + NY constraint rows per stage): they must stay below kMaxArrayElements.
void check_qp_size(const Spec& s, int nx, Diagnostics& d) {
    const Mpc& m = *s.mpc;
    const long long N = m.horizon, nu = static_cast<long long>(s.inputs.size()), ny = static_cast<long long>(s.outputs.size());
    const long long nz = nx + ny + nu, ng = 2 * nu + ny, nw = N * nu;
    long long worst = (N + 1) * nz * nz;  // Riccati (and every method's stage matrices)
    const SolverOptions::QpMethod method = m.solver.qp_method;
    const bool condensed = method == SolverOptions::QpMethod::Condensed || method == SolverOptions::QpMethod::ActiveSet ||
                           (method == SolverOptions::QpMethod::Auto && nw <= kCondensedMaxUnknowns);
    if (condensed) worst = std::max({worst, (N + 1) * nz * nw, nw * nw, N * ng * nw});
    if (condensed && method != SolverOptions::QpMethod::Condensed) worst = std::max(worst, (nw + 2 * N * ng) * (nw + 2 * N * ng));
    if (worst > kMaxArrayElements)
        d.error("mpc.horizon", "the generated QP would need arrays of up to " + std::to_string(worst) + " elements (horizon " +
                                   std::to_string(N) + ", " + std::to_string(nz) + " states z at most), more than " +
                                   std::to_string(kMaxArrayElements) + "; shorten the horizon or choose a smaller network");
}

void validate_mpc(Spec& s, int nx, Diagnostics& d) {
    Mpc& m = *s.mpc;
    const Precision P = s.precision;
    if (m.horizon < 1 || m.horizon > kMaxHorizon)
        d.error("mpc.horizon", "expected an integer in 1.." + std::to_string(kMaxHorizon) + ", got " + std::to_string(m.horizon));
    else if (nx > 0)
        check_qp_size(s, nx, d);
    if (m.terminal_weight < 0) d.error("mpc.terminal_weight", "must be >= 0, got " + num(m.terminal_weight));
    check_emitted(m.terminal_weight, "mpc.terminal_weight", P, d);
    const std::string no_bound = "; leave the bound out for none";
    std::set<std::string> seen;
    for (size_t i = 0; i < m.outputs.size(); ++i) {
        MpcOutput& o = m.outputs[i];
        const std::string p = idx("mpc.outputs", i);
        o.index = find_signal(s.outputs, o.signal);
        if (o.index < 0) d.error(p + ".signal", "\"" + o.signal + "\" names no output signal");
        else if (!seen.insert(o.signal).second) d.error(p + ".signal", "output \"" + o.signal + "\" is listed twice");
        if (o.weight < 0) d.error(p + ".weight", "must be >= 0, got " + num(o.weight));
        check_emitted(o.weight, p + ".weight", P, d);
        if (o.reference.size() == 1) check_emitted(o.reference[0], p + ".reference", P, d);
        else check_emitted(o.reference, p + ".reference", P, d);
        if (o.lower) check_emitted(*o.lower, p + ".lower", P, d, no_bound);
        if (o.upper) check_emitted(*o.upper, p + ".upper", P, d, no_bound);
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
            check_emitted(pen[k], p + "." + names[k], P, d);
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
    std::set<std::string> seen_dist;
    for (size_t i = 0; i < m.disturbance.size(); ++i) {
        MpcDisturbance& e = m.disturbance[i];
        const std::string p = idx("mpc.disturbance.outputs", i);
        e.index = find_signal(s.outputs, e.signal);
        if (e.index < 0) d.error(p + ".signal", "\"" + e.signal + "\" names no output signal");
        else if (!seen_dist.insert(e.signal).second) d.error(p + ".signal", "output \"" + e.signal + "\" is listed twice");
        if (!(e.gain > 0 && e.gain <= 1))
            d.error(p + ".gain", "expected a filter gain in (0, 1] (1: the last cycle's prediction error alone), got " + num(e.gain));
        check_emitted(e.gain, p + ".gain", P, d);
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
        check_emitted(u.weight, p + ".weight", P, d);
        check_emitted(u.reference, p + ".reference", P, d);
        check_emitted(u.lower, p + ".lower", P, d);
        check_emitted(u.upper, p + ".upper", P, d);
        check_emitted(u.rate_weight, p + ".rate_weight", P, d);
        if (u.rate_lower) check_emitted(*u.rate_lower, p + ".rate_lower", P, d, no_bound);
        if (u.rate_upper) check_emitted(*u.rate_upper, p + ".rate_upper", P, d, no_bound);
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
    check_positive_emitted(so.tol_stationarity, "mpc.solver.tol_stationarity", P, d);
    check_positive_emitted(so.tol_constraint, "mpc.solver.tol_constraint", P, d);
    check_emitted(so.regularization, "mpc.solver.regularization", P, d);
    if (so.qp_tolerance_given) check_positive_emitted(so.qp_tolerance, "mpc.solver.qp.tolerance", P, d);
    check_positive_emitted(so.qp_complementarity_tolerance, "mpc.solver.qp.complementarity_tolerance", P, d);
    if (!(so.rti_input_step_limit >= 0 && so.rti_input_step_limit <= 1))
        d.error("mpc.solver.rti_input_step_limit", "expected 0 (no limit) .. 1 (a fraction of each input's range), got " + num(so.rti_input_step_limit));
    if (so.rti_preparation_iterations < 0 || so.rti_preparation_iterations > 10)
        d.error("mpc.solver.rti_preparation_iterations", "expected 0 (classic RTI) .. 10, got " + std::to_string(so.rti_preparation_iterations));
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
        "volatile", "while", "class", "namespace", "template", "new", "delete", "this", "operator", "bool",
        // C23
        "alignas", "alignof", "constexpr", "false", "nullptr", "static_assert", "thread_local", "true", "typeof",
        "typeof_unqual"};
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
    else if (!reserved_example(s.name, s.name, true).empty())
        d.error("name", "\"" + s.name + "\" would make reserved identifiers in the generated code (" + reserved_example(s.name, s.name, true) +
                            "): the name must not start or end with an underscore or contain \"__\"");

    std::set<std::string> seen;
    validate_signals(s.inputs, "inputs", seen, s.name, d);
    validate_signals(s.outputs, "outputs", seen, s.name, d);

    if (s.network_inputs.empty()) d.error("network.inputs", "at least one network input is required");
    if (s.network_inputs.size() > kMaxNetworkInputs)
        d.error("network.inputs", "at most " + std::to_string(kMaxNetworkInputs) + " network inputs, got " + std::to_string(s.network_inputs.size()));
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
    validate_scaling(s.input_scaling, s.network_inputs.size(), "network.input_scaling", s.precision, d);
    validate_scaling(s.output_scaling, s.outputs.size(), "network.output_scaling", s.precision, d);

    if (s.layers.empty()) d.error("network.layers", "at least one layer is required");
    if (s.layers.size() > kMaxLayers)
        d.error("network.layers", "at most " + std::to_string(kMaxLayers) + " layers, got " + std::to_string(s.layers.size()));
    int width = static_cast<int>(s.network_inputs.size());
    int n_lstm = 0, nx = 0;
    for (size_t i = 0; i < s.layers.size(); ++i) {
        const Layer& L = s.layers[i];
        const std::string p = idx("network.layers", i);
        if (L.kind == Layer::Kind::Dense) {
            if (L.weights.rows == 0) { d.error(p + ".weights", "empty layer (0 rows)"); continue; }
            if (L.weights.rows > kMaxDenseWidth) {
                d.error(p + ".weights", "at most " + std::to_string(kMaxDenseWidth) + " rows (outputs of a dense layer), got " + std::to_string(L.weights.rows));
                width = -1;
                continue;
            }
            check_matrix(L.weights, L.weights.rows, width, p + ".weights", d);
            check_vector(L.bias, static_cast<size_t>(L.weights.rows), p + ".bias", d);
            check_emitted(L.weights, p + ".weights", s.precision, d);
            check_emitted(L.bias, p + ".bias", s.precision, d);
            check_emitted(L.activation.alpha, p + ".activation.alpha", s.precision, d);
            check_emitted(L.activation.slope, p + ".activation.slope", s.precision, d);
            check_emitted(L.activation.offset, p + ".activation.offset", s.precision, d);
            width = L.weights.rows;
        } else {
            ++n_lstm;
            if (L.units < 1) { d.error(p + ".units", "empty layer: units must be >= 1, got " + std::to_string(L.units)); continue; }
            if (L.units > kMaxLstmUnits) {
                d.error(p + ".units", "expected at most " + std::to_string(kMaxLstmUnits) + ", got " + std::to_string(L.units));
                width = -1;
                continue;
            }
            check_emitted(L.input_weights, p + ".input_weights", s.precision, d);
            check_emitted(L.recurrent_weights, p + ".recurrent_weights", s.precision, d);
            check_emitted(L.lstm_bias, p + ".bias", s.precision, d);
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
    if (nx > kMaxStates)
        d.error("network.layers", "the LSTM layers have " + std::to_string(nx) + " states (2 per unit), at most " + std::to_string(kMaxStates));
    if (!s.layers.empty() && n_lstm == 0) d.error("network.layers", "at least one lstm layer is required (the model state is the LSTM cell and hidden states)");
    if (!s.layers.empty() && width >= 0 && width != static_cast<int>(s.outputs.size()))
        d.error(idx("network.layers", s.layers.size() - 1), "last layer has " + std::to_string(width) + " outputs, the spec has " + std::to_string(s.outputs.size()) + " output signals");

    if (s.test_vectors.size() > kMaxTestVectors)
        d.error("test_vectors", "at most " + std::to_string(kMaxTestVectors) + " test vectors, got " + std::to_string(s.test_vectors.size()));
    for (size_t t = 0; t < s.test_vectors.size(); ++t) {
        const TestVector& tv = s.test_vectors[t];
        const std::string p = idx("test_vectors", t);
        if (tv.inputs.empty()) d.error(p + ".inputs", "at least one step is required");
        if (tv.inputs.size() > kMaxTestSteps)
            d.error(p + ".inputs", "at most " + std::to_string(kMaxTestSteps) + " steps, got " + std::to_string(tv.inputs.size()));
        if (tv.inputs.size() != tv.outputs.size())
            d.error(p + ".outputs", "expected " + std::to_string(tv.inputs.size()) + " rows (one per input row), got " + std::to_string(tv.outputs.size()));
        for (size_t k = 0; k < tv.inputs.size(); ++k) check_vector(tv.inputs[k], s.network_inputs.size(), idx(p + ".inputs", k), d);
        for (size_t k = 0; k < tv.outputs.size(); ++k) check_vector(tv.outputs[k], s.outputs.size(), idx(p + ".outputs", k), d);
        if (!tv.initial_state.empty()) check_vector(tv.initial_state, static_cast<size_t>(nx), p + ".initial_state", d);
        if (!(tv.tolerance > 0)) d.error(p + ".tolerance", "must be > 0, got " + num(tv.tolerance));
    }
    if (s.mpc) validate_mpc(s, nx <= kMaxStates ? nx : 0, d);
    return d.count() == before;
}

}  // namespace nmpcgen
