#include "emit_model.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <stdexcept>

#include "c_format.hpp"
#include "templates.hpp"

namespace nmpcgen {

using kainjow::mustache::data;
using kainjow::mustache::mustache;

namespace {

std::string render_text(const std::string& file, const std::string& text, const data& d) {
    mustache tmpl(text);
    if (!tmpl.is_valid()) throw std::runtime_error("template " + file + ": " + tmpl.error_message());
    tmpl.set_custom_escape([](const std::string& s) { return s; });
    std::string out = tmpl.render(d);
    if (!tmpl.is_valid()) throw std::runtime_error("template " + file + ": " + tmpl.error_message());
    return out;
}

// kainjow keeps the line of a section's closing tag when it skips the section (a blank line for every
// false flag). The model's templates are read with a marker after each closing tag that stands alone on
// its line, and every line that renders to whitespace and the marker alone is dropped: standalone lines
// as the mustache spec has them.
constexpr char kStandaloneMark = '\x01';

// f(line, whether a newline ends it) for each line of text
template <class F>
void for_each_line(const std::string& text, F f) {
    for (size_t pos = 0; pos < text.size();) {
        size_t eol = text.find('\n', pos);
        const bool newline = eol != std::string::npos;
        if (!newline) eol = text.size();
        f(text.substr(pos, eol - pos), newline);
        pos = eol + 1;
    }
}

std::string mark_standalone_closes(const std::string& text) {
    std::string out;
    for_each_line(text, [&out](const std::string& line, bool newline) {
        const size_t first = line.find_first_not_of(' ');
        const bool close = first != std::string::npos && line.compare(first, 3, "{{/") == 0 &&
                           line.find("}}") + 2 == line.size() && line.find("{{", first + 2) == std::string::npos;
        out += line;
        if (close) out += kStandaloneMark;
        if (newline) out += '\n';
    });
    return out;
}

std::string drop_marked_lines(const std::string& text) {
    std::string out;
    for_each_line(text, [&out](std::string line, bool newline) {
        const bool marked = line.find(kStandaloneMark) != std::string::npos;
        line.erase(std::remove(line.begin(), line.end(), kStandaloneMark), line.end());
        if (marked && line.find_first_not_of(' ') == std::string::npos) return;
        out += line;
        if (newline) out += '\n';
    });
    return out;
}

// templates/<file> for the model: standalone section lines dropped
std::string render_model_template(const std::string& file, const data& d) {
    return drop_marked_lines(render_text(file, mark_standalone_closes(template_text(file)), d));
}

}  // namespace

std::string render_template(const std::string& file, const data& d) { return render_text(file, template_text(file), d); }

std::string render_template_standalone(const std::string& file, const data& d) { return render_model_template(file, d); }

data common_data(const ModelIR& ir, const EmitInfo& info) {
    data d;
    d.set("name", ir.name);
    d.set("NAME", ir.name_upper);
    d.set("generator_version", info.generator_version);
    d.set("spec_hash", info.spec_hash);
    d.set("real", ir.precision == Precision::Float ? "float" : "double");
    d.set("is_float", ir.precision == Precision::Float);
    return d;
}

namespace {

std::string num(int v) { return std::to_string(v); }

// A number for a comment, as the spec states it
std::string text_number(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g", v);
    return buf;
}

// templates/<file> as a partial of the model (marked as above), without its final newline: the line of
// the partial tag ends it
data partial_of(const std::string& file) {
    return data{kainjow::mustache::partial{[file]() {
        std::string t = mark_standalone_closes(template_text(file));
        if (!t.empty() && t.back() == '\n') t.pop_back();
        return t;
    }}};
}

std::string activation_name(Activation::Kind k) {
    switch (k) {
        case Activation::Kind::Linear: return "linear";
        case Activation::Kind::Tanh: return "tanh";
        case Activation::Kind::Sigmoid: return "sigmoid";
        case Activation::Kind::Relu: return "relu";
        case Activation::Kind::Elu: return "elu";
        case Activation::Kind::Softplus: return "softplus";
        case Activation::Kind::HardSigmoid: return "hard_sigmoid";
    }
    return "linear";
}

// act.kind (the function's suffix), act.args (its parameters as C literals), and for the comments
// act.elu / act.hard_sigmoid (the parameters as written) or act.plain
data activation_data(const Activation& a, Precision p) {
    data d, args{data::type::list}, elu{false}, hard{false};
    if (a.kind == Activation::Kind::Elu) {
        args.push_back(c_literal(a.alpha, p));
        elu = data{};
        elu.set("alpha", text_number(a.alpha));
    } else if (a.kind == Activation::Kind::HardSigmoid) {
        args.push_back(c_literal(a.slope, p));
        args.push_back(c_literal(a.offset, p));
        hard = data{};
        hard.set("slope", text_number(a.slope));
        hard.set("offset", text_number(a.offset));
    }
    d.set("kind", activation_name(a.kind));
    d.set("args", args);
    d.set("plain", elu.is_false() && hard.is_false());
    d.set("elu", elu);
    d.set("hard_sigmoid", hard);
    return d;
}

// Rows a Jacobian kernel sums at a time (a divisor of `rows`): two in double, four in float
// (docs/performance.md, "Design choices").
int row_block(const ModelIR& ir, int rows) {
    if (ir.precision == Precision::Float && rows % 4 == 0) return 4;
    return rows % 2 == 0 ? 2 : 1;
}

// Outputs the value kernels (dense forward, LSTM gates) sum at a time along a row of W' (a divisor of
// `rows`): 8 in double, 16 in float (docs/performance.md, "Design choices").
int value_block(const ModelIR& ir, int rows) {
    for (int b = ir.precision == Precision::Float ? 16 : 8; b > 1; b /= 2)
        if (rows % b == 0) return b;
    return 1;
}

// W' (in x out) of a row-major out x in matrix: the kernels read weights by input
Matrix transposed(const Matrix& m) {
    Matrix t;
    t.rows = m.cols;
    t.cols = m.rows;
    t.data.resize(m.data.size());
    for (int r = 0; r < m.rows; ++r)
        for (int c = 0; c < m.cols; ++c) t.data[static_cast<size_t>(c) * t.cols + r] = m.at(r, c);
    return t;
}

std::string upper(std::string s) {
    for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    return s;
}

// {count} when count > 0, else false
data count_or_false(int count) {
    if (count <= 0) return data{false};
    data d;
    d.set("count", num(count));
    return d;
}

// A cache block of layers [first, last]: the layer range and its key
data cache_block(int first, int last, int relu_units) {
    data b;
    b.set("first", num(first));
    b.set("last", num(last));
    b.set("one", first == last);
    b.set("relu_units", num(relu_units));
    b.set("words", num(cache_key_words(relu_units)));
    return b;
}

data signals_data(const ModelIR& ir) {
    auto signal_list = [](const std::vector<Signal>& sigs) {
        data list{data::type::list};
        for (size_t i = 0; i < sigs.size(); ++i) {
            data e;
            e.set("index", std::to_string(i));
            e.set("signal", sigs[i].name);
            e.set("SIGNAL", upper(sigs[i].name));
            e.set("unit", sigs[i].unit);
            list.push_back(e);
        }
        return list;
    };
    data network{data::type::list};
    for (size_t i = 0; i < ir.network_inputs.size(); ++i) {
        const NetworkInputIR& ni = ir.network_inputs[i];
        const Signal& sig = ni.from_output ? ir.outputs[ni.index] : ir.inputs[ni.index];
        data e;
        e.set("position", std::to_string(i));
        e.set("from_output", ni.from_output);
        e.set("source", ni.from_output ? "y_prev" : "u");  // the argument of network_input() it reads
        e.set("index", num(ni.index));
        e.set("signal", sig.name);
        e.set("unit", sig.unit);
        network.push_back(e);
    }
    data s;
    s.set("inputs", signal_list(ir.inputs));
    s.set("outputs", signal_list(ir.outputs));
    s.set("network_inputs", network);
    return s;
}

}  // namespace

// The render context of model.c/model.h: dims, scaling, signals, flushed, reseed, uses (the helper
// functions needed), layers[] (each layer's facts and the buffers its calls read and write), chain (the
// ends of the Jacobian chain) and cache (the Jacobian cache's blocks).
void emit_model(const ModelIR& ir, const EmitInfo& info, FileSet& out) {
    const Precision p = ir.precision;
    data d = common_data(ir, info);
    for (const char* f : {"dense_layer.c.mustache", "lstm_layer.c.mustache", "activation_text.mustache",
                          "layer_range.mustache"})
        d.set(std::string(f).substr(0, std::string(f).find('.')), partial_of(f));

    data dims;
    dims.set("nu", num(ir.nu));
    dims.set("ny", num(ir.ny));
    dims.set("nv", num(ir.nv));
    dims.set("nx", num(ir.nx));
    dims.set("parameters", num(ir.parameter_count));
    dims.set("max_width", num(ir.max_width));
    dims.set("max_jac_cells", num(ir.max_jac_cells));
    d.set("dims", dims);

    data flushed;
    flushed.set("negligible", count_or_false(ir.flushed_negligible));
    flushed.set("subnormal", count_or_false(ir.flushed_subnormals));
    d.set("flushed", flushed);

    data reseed{false};
    if (ir.reseed_layer >= 0) {
        reseed = data{};
        reseed.set("layer", num(ir.reseed_layer));
        reseed.set("width", num(ir.reseed_width));
        reseed.set("cols", num(ir.reseed_cols));
    }
    d.set("reseed", reseed);

    std::vector<double> inv_scale;
    for (double s : ir.input_scale) inv_scale.push_back(1.0 / s);
    data scaling;
    scaling.set("input_offset", c_csv(ir.input_offset, p));
    scaling.set("input_inv_scale", c_csv(inv_scale, p));
    scaling.set("output_offset", c_csv(ir.output_offset, p));
    scaling.set("output_scale", c_csv(ir.output_scale, p));
    d.set("scaling", scaling);
    d.set("signals", signals_data(ir));

    // Only the activations used are emitted (no unused static functions).
    data uses;
    for (const char* k : {"linear", "tanh", "sigmoid", "relu", "elu", "softplus", "hard_sigmoid"}) uses.set(k, false);
    uses.set("nonzero_rows", false);
    uses.set("relu_key", ir.lead_relu_units > 0 || ir.trail_relu_units > 0);

    // Buffers: a/b ping-pong the values (step), Ta/Tb the (value | Jacobian) rows (step_jac); the re-seed
    // layer's rows go aside into Jh, and a seeded layer reads plain values from `seed`. A cache block's
    // value pass starts from `seed` and chains through a/b.
    const bool lead_cache = ir.lead_end > 0, trail_cache = ir.trail_block;
    const int n_layers = static_cast<int>(ir.layers.size());
    data cache_lead{false}, cache_trail{false};
    if (lead_cache) {
        cache_lead = cache_block(0, ir.lead_end - 1, ir.lead_relu_units);
        cache_lead.set("gate_layer", num(ir.lead_end));
        cache_lead.set("gate_rows", num(4 * ir.layers[static_cast<size_t>(ir.lead_end)].units));
    }
    if (trail_cache) cache_trail = cache_block(ir.reseed_layer + 1, n_layers - 1, ir.trail_relu_units);
    data layers{data::type::list}, lead_layers{data::type::list}, trail_layers{data::type::list};
    std::string key_in = "seed";
    bool use_b = false;  // a block of two layers or more chains through b as well
    bool in_a = true;
    std::string t_cur = "Ta";
    int cols = ir.nv;
    for (const LayerIR& l : ir.layers) {
        const bool dense = l.kind == Layer::Kind::Dense;
        const std::string t_out = l.index == ir.reseed_layer ? "Jh" : t_cur == "Ta" ? "Tb" : "Ta";
        data ld;
        ld.set("dense", dense);
        ld.set("lstm", !dense);
        ld.set("index", num(l.index));
        ld.set("in", num(l.in));
        ld.set("out", num(l.out));
        ld.set("skip_zero_inputs", l.skip_zero_inputs);
        ld.set("skip_zero_values", l.skip_zero_values);
        if (l.skip_zero_inputs || l.skip_zero_values) uses.set("nonzero_rows", true);
        ld.set("v_in", in_a ? "a" : "b");
        ld.set("v_out", in_a ? "b" : "a");
        ld.set("t_in", dense && l.seeded ? "seed" : t_cur);
        ld.set("t_out", t_out);
        ld.set("relu", dense && l.activation.kind == Activation::Kind::Relu);
        if (dense) {
            uses.set(activation_name(l.activation.kind), true);
            ld.set("cols", num(l.jac_cols_in));
            ld.set("seeded", l.seeded);
            ld.set("from_inputs", l.index == 0);
            ld.set("reseed_h", l.seeded && l.index > 0 && !trail_cache);  // copy h's values into seed first
            ld.set("row_block", num(row_block(ir, l.out)));
            ld.set("value_block", num(value_block(ir, l.out)));
            ld.set("weights_t", c_rows(transposed(l.weights), p));
            if (l.seeded) ld.set("weights", c_rows(l.weights, p));
            ld.set("bias", c_list(l.bias, p));
            ld.set("act", activation_data(l.activation, p));
        } else {
            ld.set("units", num(l.units));
            ld.set("state_offset", num(l.state_offset));
            ld.set("cols_in", num(l.jac_cols_in));
            ld.set("cols", num(l.jac_cols_out));
            data order{data::type::list};
            for (size_t g = 0; g < l.spec_gate_order.size(); ++g) {
                data e;
                e.set("gate", l.spec_gate_order[g]);
                e.set("first", g == 0);
                order.push_back(e);
            }
            ld.set("gate_order", order);
            ld.set("input_weights_t", c_rows(transposed(l.input_weights), p));
            ld.set("value_block", num(value_block(ir, 4 * l.units)));
            ld.set("recurrent_weights", c_rows(l.recurrent_weights, p));
            ld.set("bias", c_list(l.lstm_bias, p));
            ld.set("updated", l.output_updated_hidden);
            ld.set("gate_values", lead_cache && l.index == ir.lead_end);
            ld.set("row_block", num(row_block(ir, 4 * l.units)));
        }
        const bool in_lead = lead_cache && l.index < ir.lead_end;
        const bool in_trail = trail_cache && l.index > ir.reseed_layer;
        ld.set("in_mid", !in_lead && !in_trail && !(lead_cache && l.index == ir.lead_end));
        if (in_lead || in_trail) {
            if (l.index == 0 || l.index == ir.reseed_layer + 1) key_in = "seed";
            const std::string key_out = key_in == "a" ? "b" : "a";
            ld.set("key_in", key_in);
            ld.set("key_out", key_out);
            if (key_out == "b") use_b = true;
            key_in = key_out;
            if (in_lead && l.index + 1 == ir.lead_end) {
                cache_lead.set("values", key_out);
                cache_lead.set("gate_in", t_out);
            }
            if (in_trail) cache_trail.set("values", key_out);
            (in_lead ? lead_layers : trail_layers).push_back(ld);
        } else if (lead_cache && l.index == ir.lead_end) {
            cache_lead.set("cell_out", t_out);
        }
        layers.push_back(ld);
        in_a = !in_a;
        t_cur = t_out;
        cols = l.jac_cols_out;
    }
    if (lead_cache) cache_lead.set("layers", lead_layers);
    if (trail_cache) cache_trail.set("layers", trail_layers);
    d.set("layers", layers);
    d.set("uses", uses);

    data chain;
    chain.set("identity_rows", ir.layers.empty() || !ir.layers.front().seeded);  // Ta starts as (seed | I)
    chain.set("values", in_a ? "a" : "b");
    chain.set("rows", t_cur);
    chain.set("cols", num(cols));
    d.set("chain", chain);

    data cache;
    cache.set("any", lead_cache || trail_cache);
    cache.set("b", use_b);
    cache.set("blocks", num(static_cast<int>(lead_cache) + static_cast<int>(trail_cache)));
    cache.set("entries", num(ir.jac_cache_entries));
    cache.set("lead", cache_lead);
    cache.set("trail", cache_trail);
    d.set("cache", cache);

    out[ir.name + "_model.c"] = render_model_template("model.c.mustache", d);
    out[ir.name + "_model.h"] = render_model_template("model.h.mustache", d);
}

}  // namespace nmpcgen
