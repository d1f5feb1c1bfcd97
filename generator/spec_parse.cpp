#include "spec_parse.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <set>

#include <nlohmann/json.hpp>

#include <sys/stat.h>

namespace nmpcgen {
namespace {

using json = nlohmann::json;

std::string type_name(const json& j) {
    switch (j.type()) {
        case json::value_t::null: return "null";
        case json::value_t::boolean: return "a boolean";
        case json::value_t::string: return "a string";
        case json::value_t::array: return "an array";
        case json::value_t::object: return "an object";
        case json::value_t::number_integer:
        case json::value_t::number_unsigned:
        case json::value_t::number_float: return "a number";
        default: return "an unsupported value";
    }
}

std::string join_path(const std::string& base, const std::string& key) {
    return base.empty() ? key : base + "." + key;
}
std::string index_path(const std::string& base, size_t i) {
    return base + "[" + std::to_string(i) + "]";
}

// Integers beyond this magnitude are refused while parsing; validation bounds each field further.
constexpr long long kIntegerLimit = 1000000000LL;

// Reads one JSON object: each getter marks its key as known; finish() reports the unknown ones.
class ObjectReader {
public:
    ObjectReader(const json& j, std::string path, Diagnostics& d) : j_(j), path_(std::move(path)), d_(d) {
        if (!j_.is_object()) {
            d_.error(path_, "expected an object, got " + type_name(j_));
            valid_ = false;
        }
    }
    bool valid() const { return valid_; }
    Diagnostics& diag() { return d_; }
    const std::string& path() const { return path_; }
    std::string sub(const std::string& key) const { return join_path(path_, key); }

    bool has(const std::string& key) {
        known_.insert(key);
        return valid_ && j_.contains(key);
    }
    // Returns the member or nullptr; a required missing member is an error.
    const json* get(const std::string& key, bool required) {
        known_.insert(key);
        if (!valid_) return nullptr;
        auto it = j_.find(key);
        if (it == j_.end()) {
            if (required) d_.error(sub(key), "required field is missing");
            return nullptr;
        }
        return &*it;
    }
    std::optional<std::string> str(const std::string& key, bool required) {
        const json* v = get(key, required);
        if (!v) return std::nullopt;
        if (!v->is_string()) {
            d_.error(sub(key), "expected a string, got " + type_name(*v));
            return std::nullopt;
        }
        return v->get<std::string>();
    }
    std::optional<double> num(const std::string& key, bool required) {
        const json* v = get(key, required);
        if (!v) return std::nullopt;
        return number(*v, sub(key), d_);
    }
    std::optional<int> integer(const std::string& key, bool required) {
        const json* v = get(key, required);
        if (!v) return std::nullopt;
        // beyond 64 bits the JSON library holds an integer as a double: out of range, not fractional
        const bool beyond = v->is_number_float() && !(std::abs(v->get<double>()) <= kIntegerLimit);
        if (!v->is_number_integer() && !v->is_number_unsigned() && !beyond) {
            d_.error(sub(key), "expected an integer, got " + (v->is_number() ? std::string("a fractional number") : type_name(*v)));
            return std::nullopt;
        }
        if (beyond || (v->is_number_unsigned() && v->get<unsigned long long>() > kIntegerLimit) ||
            (v->is_number_integer() && std::llabs(v->get<long long>()) > kIntegerLimit)) {
            d_.error(sub(key), "integer out of range: " + v->dump() + " (at most " + std::to_string(kIntegerLimit) + " in magnitude)");
            return std::nullopt;
        }
        return static_cast<int>(v->get<long long>());
    }
    std::optional<bool> boolean(const std::string& key, bool required) {
        const json* v = get(key, required);
        if (!v) return std::nullopt;
        if (!v->is_boolean()) {
            d_.error(sub(key), "expected true or false, got " + type_name(*v));
            return std::nullopt;
        }
        return v->get<bool>();
    }
    // Every member not asked for is an error: a misspelt option must never be silently ignored.
    void finish() {
        if (!valid_) return;
        for (auto it = j_.begin(); it != j_.end(); ++it)
            if (!known_.count(it.key())) d_.error(sub(it.key()), "unknown field");
    }

    static std::optional<double> number(const json& v, const std::string& path, Diagnostics& d) {
        if (!v.is_number()) {
            d.error(path, "expected a number, got " + type_name(v));
            return std::nullopt;
        }
        const double x = v.get<double>();
        if (!std::isfinite(x)) {
            d.error(path, "number is not finite");
            return std::nullopt;
        }
        return x;
    }

private:
    const json& j_;
    std::string path_;
    Diagnostics& d_;
    bool valid_ = true;
    std::set<std::string> known_;
};

std::optional<std::vector<double>> number_array(const json& v, const std::string& path, Diagnostics& d) {
    if (!v.is_array()) {
        d.error(path, "expected an array of numbers, got " + type_name(v));
        return std::nullopt;
    }
    std::vector<double> out;
    bool ok = true;
    for (size_t i = 0; i < v.size(); ++i) {
        auto x = ObjectReader::number(v[i], index_path(path, i), d);
        if (x) out.push_back(*x); else ok = false;
    }
    if (!ok) return std::nullopt;
    return out;
}


std::optional<std::vector<double>> number_array(ObjectReader& r, const std::string& key, bool required) {
    const json* v = r.get(key, required);
    if (!v) return std::nullopt;
    return number_array(*v, r.sub(key), r.diag());
}

// A matrix is {"shape": [rows, cols], "data": [[row 0], [row 1], ...]}; data must agree with shape.
std::optional<Matrix> matrix(ObjectReader& parent, const std::string& key) {
    const json* v = parent.get(key, true);
    if (!v) return std::nullopt;
    Diagnostics& d = parent.diag();
    ObjectReader r(*v, parent.sub(key), d);
    if (!r.valid()) return std::nullopt;
    const json* shape = r.get("shape", true);
    const json* data = r.get("data", true);
    r.finish();
    if (!shape || !data) return std::nullopt;
    if (!shape->is_array() || shape->size() != 2 || !(*shape)[0].is_number_integer() ||
        !(*shape)[1].is_number_integer() || (*shape)[0].get<long long>() < 0 || (*shape)[1].get<long long>() < 0 ||
        (*shape)[0].get<long long>() > 100000 || (*shape)[1].get<long long>() > 100000) {
        d.error(r.sub("shape"), "expected [rows, cols] with two integers in 0..100000");
        return std::nullopt;
    }
    Matrix m;
    m.rows = (*shape)[0].get<int>();
    m.cols = (*shape)[1].get<int>();
    if (!data->is_array()) {
        d.error(r.sub("data"), "expected an array of rows, got " + type_name(*data));
        return std::nullopt;
    }
    bool ok = true;
    const size_t nrows = data->size();
    size_t ncols = nrows ? ((*data)[0].is_array() ? (*data)[0].size() : 0) : 0;
    for (size_t i = 0; i < nrows; ++i) {
        auto row = number_array((*data)[i], index_path(r.sub("data"), i), d);
        if (!row) { ok = false; continue; }
        if (row->size() != ncols) {
            d.error(index_path(r.sub("data"), i),
                    "row has " + std::to_string(row->size()) + " entries, row 0 has " + std::to_string(ncols));
            ok = false;
            continue;
        }
        m.data.insert(m.data.end(), row->begin(), row->end());
    }
    if (!ok) return std::nullopt;
    if (nrows == 0 && m.rows == 0) return m;  // an empty matrix; validation says which layer is empty
    if (nrows != static_cast<size_t>(m.rows) || ncols != static_cast<size_t>(m.cols)) {
        d.error(r.sub("data"), "shape says " + std::to_string(m.rows) + "x" + std::to_string(m.cols) +
                                   ", data is " + std::to_string(nrows) + "x" + std::to_string(ncols));
        return std::nullopt;
    }
    return m;
}

// Signals: [{"name": ..., "unit": ..., "range": [min, max]}]
std::vector<Signal> signals(ObjectReader& top, const std::string& key) {
    std::vector<Signal> out;
    const json* v = top.get(key, true);
    if (!v) return out;
    if (!v->is_array()) {
        top.diag().error(top.sub(key), "expected an array of signals, got " + type_name(*v));
        return out;
    }
    for (size_t i = 0; i < v->size(); ++i) {
        ObjectReader r((*v)[i], index_path(top.sub(key), i), top.diag());
        if (!r.valid()) continue;
        Signal s;
        s.name = r.str("name", true).value_or("");
        s.unit = r.str("unit", true).value_or("");
        if (auto range = number_array(r, "range", true)) {
            if (range->size() != 2) r.diag().error(r.sub("range"), "expected [min, max], got " + std::to_string(range->size()) + " numbers");
            else { s.min = (*range)[0]; s.max = (*range)[1]; }
        }
        r.finish();
        out.push_back(s);
    }
    return out;
}

std::optional<Activation> activation(ObjectReader& layer) {
    const json* v = layer.get("activation", true);
    if (!v) return std::nullopt;
    Diagnostics& d = layer.diag();
    const std::string path = layer.sub("activation");
    std::string kind;
    std::optional<ObjectReader> obj;
    if (v->is_string()) {
        kind = v->get<std::string>();
    } else if (v->is_object()) {
        obj.emplace(*v, path, d);
        auto t = obj->str("type", true);
        if (!t) { obj->finish(); return std::nullopt; }
        kind = *t;
    } else {
        d.error(path, "expected an activation name or object, got " + type_name(*v));
        return std::nullopt;
    }
    Activation a;
    static const std::pair<const char*, Activation::Kind> names[] = {
        {"linear", Activation::Kind::Linear}, {"tanh", Activation::Kind::Tanh},
        {"sigmoid", Activation::Kind::Sigmoid}, {"relu", Activation::Kind::Relu},
        {"elu", Activation::Kind::Elu}, {"softplus", Activation::Kind::Softplus},
        {"hard_sigmoid", Activation::Kind::HardSigmoid}};
    bool found = false;
    for (const auto& [n, k] : names) if (kind == n) { a.kind = k; found = true; }
    if (!found) {
        d.error(obj ? obj->sub("type") : path,
                "unknown activation \"" + kind + "\" (expected linear, tanh, sigmoid, relu, elu, softplus or hard_sigmoid)");
        if (obj) obj->finish();
        return std::nullopt;
    }
    bool ok = true;
    if (a.kind == Activation::Kind::HardSigmoid) {
        // Frameworks disagree (Keras 0.2x+0.5, PyTorch x/6+0.5): the numbers must be written out.
        if (!obj) {
            d.error(path, "hard_sigmoid needs its slope and offset written out: {\"type\": \"hard_sigmoid\", \"slope\": ..., \"offset\": ...}");
            return std::nullopt;
        }
        auto s = obj->num("slope", true);
        auto o = obj->num("offset", true);
        if (s && o) { a.slope = *s; a.offset = *o; } else ok = false;
    } else if (a.kind == Activation::Kind::Elu && obj) {
        if (auto al = obj->num("alpha", false)) a.alpha = *al;
    }
    if (obj) obj->finish();
    if (!ok) return std::nullopt;
    return a;
}

std::optional<Layer> layer(const json& v, const std::string& path, Diagnostics& d) {
    ObjectReader r(v, path, d);
    if (!r.valid()) return std::nullopt;
    auto type = r.str("type", true);
    if (!type) { r.finish(); return std::nullopt; }
    Layer L;
    bool ok = true;
    if (*type == "dense") {
        L.kind = Layer::Kind::Dense;
        auto w = matrix(r, "weights");
        auto b = number_array(r, "bias", true);
        auto a = activation(r);
        if (w && b && a) { L.weights = *w; L.bias = *b; L.activation = *a; } else ok = false;
    } else if (*type == "lstm") {
        L.kind = Layer::Kind::Lstm;
        auto units = r.integer("units", true);
        auto wi = matrix(r, "input_weights");
        auto wr = matrix(r, "recurrent_weights");
        auto b = number_array(r, "bias", true);
        std::vector<std::string> order;
        if (const json* g = r.get("gate_order", true)) {
            if (!g->is_array()) { d.error(r.sub("gate_order"), "expected an array of gate names"); ok = false; }
            else for (size_t i = 0; i < g->size(); ++i) {
                if (!(*g)[i].is_string()) { d.error(index_path(r.sub("gate_order"), i), "expected a gate name"); ok = false; }
                else order.push_back((*g)[i].get<std::string>());
            }
        } else ok = false;
        if (auto out = r.str("output", false)) {
            if (*out == "updated_hidden") L.output_updated_hidden = true;
            else if (*out == "previous_hidden") L.output_updated_hidden = false;
            else { d.error(r.sub("output"), "expected \"updated_hidden\" or \"previous_hidden\", got \"" + *out + "\""); ok = false; }
        }
        if (units && wi && wr && b) {
            L.units = *units; L.input_weights = *wi; L.recurrent_weights = *wr; L.lstm_bias = *b; L.gate_order = order;
        } else ok = false;
    } else {
        // the other fields cannot be judged without knowing the type: report only this
        d.error(r.sub("type"), "unknown layer type \"" + *type + "\" (expected dense or lstm)");
        return std::nullopt;
    }
    r.finish();
    if (!ok) return std::nullopt;
    return L;
}

std::optional<Scaling> scaling(ObjectReader& parent, const std::string& key) {
    const json* v = parent.get(key, true);
    if (!v) return std::nullopt;
    ObjectReader r(*v, parent.sub(key), parent.diag());
    if (!r.valid()) return std::nullopt;
    auto off = number_array(r, "offset", true);
    auto sc = number_array(r, "scale", true);
    r.finish();
    if (!off || !sc) return std::nullopt;
    return Scaling{*off, *sc};
}

std::vector<std::vector<double>> number_rows(ObjectReader& r, const std::string& key, bool& ok) {
    std::vector<std::vector<double>> rows;
    const json* v = r.get(key, true);
    if (!v) { ok = false; return rows; }
    if (!v->is_array()) { r.diag().error(r.sub(key), "expected an array of rows, got " + type_name(*v)); ok = false; return rows; }
    for (size_t i = 0; i < v->size(); ++i) {
        auto row = number_array((*v)[i], index_path(r.sub(key), i), r.diag());
        if (row) rows.push_back(*row); else ok = false;
    }
    return rows;
}

std::optional<Mpc> mpc(const json& v, const std::string& path, Diagnostics& d) {
    ObjectReader r(v, path, d);
    if (!r.valid()) return std::nullopt;
    Mpc m;
    m.horizon = r.integer("horizon", true).value_or(0);
    m.terminal_weight = r.num("terminal_weight", false).value_or(0.0);
    if (const json* outs = r.get("outputs", false)) {
        if (!outs->is_array()) d.error(r.sub("outputs"), "expected an array, got " + type_name(*outs));
        else for (size_t i = 0; i < outs->size(); ++i) {
            ObjectReader o((*outs)[i], index_path(r.sub("outputs"), i), d);
            if (!o.valid()) continue;
            MpcOutput mo;
            mo.signal = o.str("signal", true).value_or("");
            mo.weight = o.num("weight", false).value_or(0.0);
            if (const json* ref = o.get("reference", false)) {
                if (ref->is_array()) { if (auto a = number_array(*ref, o.sub("reference"), d)) mo.reference = *a; }
                else if (auto x = ObjectReader::number(*ref, o.sub("reference"), d)) mo.reference = {*x};
            }
            mo.lower = o.num("lower", false);
            mo.upper = o.num("upper", false);
            mo.soft = o.boolean("soft", false).value_or(false);
            mo.zl = o.num("zl", false).value_or(0.0);
            mo.zu = o.num("zu", false).value_or(0.0);
            mo.Zl = o.num("Zl", false).value_or(0.0);
            mo.Zu = o.num("Zu", false).value_or(0.0);
            o.finish();
            m.outputs.push_back(mo);
        }
    }
    if (const json* ins = r.get("inputs", true)) {
        if (!ins->is_array()) d.error(r.sub("inputs"), "expected an array, got " + type_name(*ins));
        else for (size_t i = 0; i < ins->size(); ++i) {
            ObjectReader o((*ins)[i], index_path(r.sub("inputs"), i), d);
            if (!o.valid()) continue;
            MpcInput mi;
            mi.signal = o.str("signal", true).value_or("");
            mi.weight = o.num("weight", false).value_or(0.0);
            mi.reference = o.num("reference", false).value_or(0.0);
            mi.lower = o.num("lower", true).value_or(0.0);
            mi.upper = o.num("upper", true).value_or(0.0);
            mi.rate_weight = o.num("rate_weight", false).value_or(0.0);
            mi.rate_lower = o.num("rate_lower", false);
            mi.rate_upper = o.num("rate_upper", false);
            o.finish();
            m.inputs.push_back(mi);
        }
    }
    if (const json* dv = r.get("disturbance", false)) {
        ObjectReader dr(*dv, r.sub("disturbance"), d);
        if (dr.valid()) {
            if (const json* outs = dr.get("outputs", true)) {
                if (!outs->is_array()) d.error(dr.sub("outputs"), "expected an array, got " + type_name(*outs));
                else if (outs->empty()) d.error(dr.sub("outputs"), "expected at least one output (leave mpc.disturbance out for none)");
                else for (size_t i = 0; i < outs->size(); ++i) {
                    ObjectReader o((*outs)[i], index_path(dr.sub("outputs"), i), d);
                    if (!o.valid()) continue;
                    MpcDisturbance md;
                    md.signal = o.str("signal", true).value_or("");
                    md.gain = o.num("gain", true).value_or(0.0);
                    o.finish();
                    m.disturbance.push_back(md);
                }
            }
            dr.finish();
        }
    }
    if (const json* sv = r.get("solver", false)) {
        ObjectReader s(*sv, r.sub("solver"), d);
        if (s.valid()) {
            SolverOptions& so = m.solver;
            if (auto mode = s.str("mode", false)) {
                if (*mode == "sqp") so.mode = SolverOptions::Mode::Sqp;
                else if (*mode == "rti") so.mode = SolverOptions::Mode::Rti;
                else d.error(s.sub("mode"), "expected \"sqp\" or \"rti\", got \"" + *mode + "\"");
            }
            so.max_sqp_iterations = s.integer("max_iterations", false).value_or(so.max_sqp_iterations);
            so.tol_stationarity = s.num("tol_stationarity", false).value_or(so.tol_stationarity);
            so.tol_constraint = s.num("tol_constraint", false).value_or(so.tol_constraint);
            if (auto g = s.str("globalization", false)) {
                if (*g == "fixed_step") so.globalization = SolverOptions::Globalization::FixedStep;
                else if (*g == "merit_backtracking") so.globalization = SolverOptions::Globalization::MeritBacktracking;
                else d.error(s.sub("globalization"), "expected \"fixed_step\" or \"merit_backtracking\", got \"" + *g + "\"");
            }
            so.max_line_search_steps = s.integer("max_line_search_steps", false).value_or(so.max_line_search_steps);
            so.regularization = s.num("regularization", false).value_or(so.regularization);
            so.jacobian_cache = s.boolean("jacobian_cache", false).value_or(so.jacobian_cache);
            so.rti_input_step_limit = s.num("rti_input_step_limit", false).value_or(so.rti_input_step_limit);
            so.rti_preparation_iterations = s.integer("rti_preparation_iterations", false).value_or(so.rti_preparation_iterations);
            if (const json* qv = s.get("qp", false)) {
                ObjectReader q(*qv, s.sub("qp"), d);
                if (q.valid()) {
                    if (auto meth = q.str("method", false)) {
                        if (*meth == "auto") so.qp_method = SolverOptions::QpMethod::Auto;
                        else if (*meth == "riccati") so.qp_method = SolverOptions::QpMethod::Riccati;
                        else if (*meth == "condensed") so.qp_method = SolverOptions::QpMethod::Condensed;
                        else if (*meth == "active_set") so.qp_method = SolverOptions::QpMethod::ActiveSet;
                        else d.error(q.sub("method"), "expected \"auto\", \"riccati\", \"condensed\" or \"active_set\", got \"" + *meth + "\"");
                    }
                    if (auto n = q.integer("max_iterations", false)) { so.qp_max_iterations = *n; so.qp_max_iterations_given = true; }
                    if (auto t = q.num("tolerance", false)) { so.qp_tolerance = *t; so.qp_tolerance_given = true; }
                    so.qp_complementarity_tolerance =
                        q.num("complementarity_tolerance", false).value_or(so.qp_complementarity_tolerance);
                    so.qp_warm_start = q.boolean("warm_start", false).value_or(so.qp_warm_start);
                }
                q.finish();
            }
        }
        s.finish();
    }
    r.finish();
    return m;
}

// nlohmann reports a byte offset; users want line and column.
std::string line_col(const std::string& text, size_t byte) {
    size_t line = 1, col = 1;
    for (size_t i = 0; i < byte && i < text.size(); ++i) {
        if (text[i] == '\n') { ++line; col = 1; } else ++col;
    }
    return "line " + std::to_string(line) + ", column " + std::to_string(col);
}

// Depth of [ and { nesting outside strings: the JSON library and the hash walk the document
// recursively, so a hostile file with 100,000 levels would overflow the stack. Specs need 6.
size_t nesting_depth(const std::string& text, size_t limit, size_t& where) {
    size_t depth = 0, worst = 0;
    bool in_string = false, escaped = false;
    for (size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (in_string) {
            if (escaped) escaped = false;
            else if (c == '\\') escaped = true;
            else if (c == '"') in_string = false;
        } else if (c == '"') in_string = true;
        else if (c == '[' || c == '{') { if (++depth > worst) { worst = depth; if (worst == limit + 1) where = i; } }
        else if (c == ']' || c == '}') { if (depth) --depth; }
    }
    return worst;
}

// Records the JSON path of every key that occurs twice in one object (the JSON library would keep the
// last value silently). Called by the parser for each event, in document order.
class DuplicateKeys {
public:
    explicit DuplicateKeys(std::vector<std::string>& found) : found_(found) {}
    bool operator()(int, json::parse_event_t event, json& parsed) {
        using E = json::parse_event_t;
        switch (event) {
            case E::object_start: stack_.push_back({true}); break;
            case E::array_start: stack_.push_back({false}); break;
            case E::key:
                stack_.back().key = parsed.get<std::string>();
                if (!stack_.back().keys.insert(stack_.back().key).second) found_.push_back(path());
                break;
            case E::object_end:
            case E::array_end:
                stack_.pop_back();
                element_done();
                break;
            case E::value: element_done(); break;
        }
        return true;
    }

private:
    struct Frame {
        bool object;
        std::set<std::string> keys = {};
        std::string key = {};  // objects: the member being read
        size_t index = 0;      // arrays: the element being read
    };
    void element_done() {
        if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
    }
    std::string path() const {
        std::string p;
        for (const Frame& f : stack_) p = f.object ? join_path(p, f.key) : index_path(p, f.index);
        return p;
    }
    std::vector<Frame> stack_;
    std::vector<std::string>& found_;
};

}  // namespace

std::optional<Spec> parse_spec(const std::string& text, Diagnostics& d) {
    json j;
    size_t deep_at = 0;
    if (nesting_depth(text, 64, deep_at) > 64) {
        d.error("", "not a spec: arrays and objects nested deeper than 64 levels (at " + line_col(text, deep_at) + ")");
        return std::nullopt;
    }
    std::vector<std::string> duplicates;
    try {
        j = json::parse(text, DuplicateKeys(duplicates));
    } catch (const json::parse_error& e) {
        // e.what() ends with nlohmann's own description of the token; keep only that part.
        std::string what = e.what();
        const auto colon = what.find("syntax error");
        const std::string detail = colon != std::string::npos ? what.substr(colon) : what;
        d.error("", "not valid JSON at " + line_col(text, e.byte ? e.byte - 1 : 0) + ": " + detail);
        return std::nullopt;
    } catch (const json::exception& e) {
        // a number that does not fit a double (1e999): the only way a non-finite value reaches JSON
        std::string what = e.what();
        std::string where;
        const auto q1 = what.find('\''), q2 = what.rfind('\'');
        if (q1 != std::string::npos && q2 > q1) {
            const auto pos = text.find(what.substr(q1 + 1, q2 - q1 - 1));
            if (pos != std::string::npos) where = " at " + line_col(text, pos);
        }
        d.error("", "not valid JSON" + where + ": number is not finite (" + what.substr(what.find(']') + 2) + ")");
        return std::nullopt;
    }
    for (const std::string& p : duplicates) d.error(p, "duplicate key (the object already has a field of this name)");
    if (!duplicates.empty()) return std::nullopt;
    const size_t before = d.count();
    ObjectReader top(j, "", d);
    std::string hash;
    {
        // nlohmann's objects keep keys sorted, so dump() is canonical: formatting does not change the hash.
        unsigned long long h = 1469598103934665603ULL;
        for (unsigned char c : j.dump()) { h ^= c; h *= 1099511628211ULL; }
        char buf[17];
        std::snprintf(buf, sizeof buf, "%016llx", h);
        hash = buf;
    }
    if (!top.valid()) return std::nullopt;
    Spec s;
    s.hash = hash;
    s.format = top.str("format", true).value_or("");
    s.version = top.integer("version", true).value_or(0);
    s.name = top.str("name", true).value_or("");
    s.description = top.str("description", false).value_or("");
    if (auto p = top.str("precision", false)) {
        if (*p == "double") s.precision = Precision::Double;
        else if (*p == "float") s.precision = Precision::Float;
        else d.error("precision", "expected \"double\" or \"float\", got \"" + *p + "\"");
    }
    s.inputs = signals(top, "inputs");
    s.outputs = signals(top, "outputs");

    if (const json* net = top.get("network", true)) {
        ObjectReader n(*net, "network", d);
        if (n.valid()) {
            if (const json* ins = n.get("inputs", true)) {
                if (!ins->is_array()) d.error("network.inputs", "expected an array, got " + type_name(*ins));
                else for (size_t i = 0; i < ins->size(); ++i) {
                    ObjectReader e((*ins)[i], index_path("network.inputs", i), d);
                    if (!e.valid()) continue;
                    NetworkInput ni;
                    if (auto src = e.str("source", true)) {
                        if (*src == "input") ni.source = NetworkInput::Source::Input;
                        else if (*src == "output") ni.source = NetworkInput::Source::Output;
                        else d.error(e.sub("source"), "expected \"input\" (manipulated input at cycle k) or \"output\" (output fed back from cycle k-1), got \"" + *src + "\"");
                    }
                    ni.signal = e.str("signal", true).value_or("");
                    e.finish();
                    s.network_inputs.push_back(ni);
                }
            }
            if (auto sc = scaling(n, "input_scaling")) s.input_scaling = *sc;
            if (auto sc = scaling(n, "output_scaling")) s.output_scaling = *sc;
            if (const json* layers = n.get("layers", true)) {
                if (!layers->is_array()) d.error("network.layers", "expected an array, got " + type_name(*layers));
                else for (size_t i = 0; i < layers->size(); ++i)
                    if (auto L = layer((*layers)[i], index_path("network.layers", i), d)) s.layers.push_back(*L);
                    else s.layers.push_back(Layer{});  // keep indices aligned; the error is recorded
            }
        }
        n.finish();
    }

    if (const json* tvs = top.get("test_vectors", false)) {
        if (!tvs->is_array()) d.error("test_vectors", "expected an array, got " + type_name(*tvs));
        else for (size_t i = 0; i < tvs->size(); ++i) {
            ObjectReader t((*tvs)[i], index_path("test_vectors", i), d);
            if (!t.valid()) continue;
            TestVector tv;
            bool ok = true;
            tv.name = t.str("name", false).value_or("test_vector_" + std::to_string(i));
            tv.inputs = number_rows(t, "inputs", ok);
            tv.outputs = number_rows(t, "outputs", ok);
            if (t.has("initial_state")) tv.initial_state = number_array(t, "initial_state", false).value_or(std::vector<double>{});
            tv.tolerance = t.num("tolerance", false).value_or(tv.tolerance);
            t.finish();
            s.test_vectors.push_back(tv);
        }
    }
    if (const json* m = top.get("mpc", false))
        if (auto mm = mpc(*m, "mpc", d)) s.mpc = *mm;
    top.finish();
    if (d.count() != before) return std::nullopt;
    return s;
}

std::optional<std::string> read_spec_file(const std::string& path, size_t max_bytes, Diagnostics& d) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) {
        d.error("", "cannot read spec file \"" + path + "\": " + std::strerror(errno));
        return std::nullopt;
    }
    if (S_ISDIR(st.st_mode)) {
        d.error("", "cannot read spec file \"" + path + "\": it is a directory");
        return std::nullopt;
    }
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        d.error("", "cannot read spec file \"" + path + "\": " + std::strerror(errno));
        return std::nullopt;
    }
    // read at most one byte beyond the limit: a device or a pipe may never end
    std::string text;
    char buf[65536];
    while (in && text.size() <= max_bytes) {
        in.read(buf, static_cast<std::streamsize>(std::min(sizeof buf, max_bytes + 1 - text.size())));
        text.append(buf, static_cast<size_t>(in.gcount()));
    }
    if (text.size() > max_bytes) {
        d.error("", "spec file \"" + path + "\" is larger than the limit of " + std::to_string(max_bytes >> 20) +
                        " MiB (--max-spec-size raises it)");
        return std::nullopt;
    }
    if (in.bad()) {
        d.error("", "cannot read spec file \"" + path + "\": read error");
        return std::nullopt;
    }
    return text;
}

std::optional<Spec> parse_spec_file(const std::string& path, Diagnostics& d) {
    auto text = read_spec_file(path, kDefaultSpecSizeLimit, d);
    if (!text) return std::nullopt;
    return parse_spec(*text, d);
}

}  // namespace nmpcgen
