#include "emit_model.hpp"

#include <cctype>
#include <stdexcept>

#include "c_format.hpp"
#include "templates.hpp"

namespace nmpcgen {

using kainjow::mustache::data;
using kainjow::mustache::mustache;

std::string render_template(const std::string& file, const data& d) {
    mustache tmpl(template_text(file));
    if (!tmpl.is_valid()) throw std::runtime_error("template " + file + ": " + tmpl.error_message());
    tmpl.set_custom_escape([](const std::string& s) { return s; });
    std::string out = tmpl.render(d);
    if (!tmpl.is_valid()) throw std::runtime_error("template " + file + ": " + tmpl.error_message());
    return out;
}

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

std::string activation_call(const ModelIR& ir, const Activation& a) {
    const std::string f = ir.name + "_act_" + activation_name(a.kind);
    switch (a.kind) {
        case Activation::Kind::Elu: return f + "(s, " + c_literal(a.alpha, ir.precision) + ", &d)";
        case Activation::Kind::HardSigmoid:
            return f + "(s, " + c_literal(a.slope, ir.precision) + ", " + c_literal(a.offset, ir.precision) + ", &d)";
        default: return f + "(s, &d)";
    }
}

std::string activation_text(const Activation& a) {
    char buf[128];
    switch (a.kind) {
        case Activation::Kind::Elu: std::snprintf(buf, sizeof buf, "elu (alpha %.9g)", a.alpha); return buf;
        case Activation::Kind::HardSigmoid:
            std::snprintf(buf, sizeof buf, "hard sigmoid clamp(%.9g x + %.9g, 0, 1)", a.slope, a.offset); return buf;
        default: return activation_name(a.kind);
    }
}

// Rows a Jacobian kernel sums at a time (a divisor of `rows`): two in double, four in float (measured
// with nmpc_bench, gcc 12 -O3 SSE2: more rows are slower in double, fewer in float).
int row_block(const ModelIR& ir, int rows) {
    if (ir.precision == Precision::Float && rows % 4 == 0) return 4;
    return rows % 2 == 0 ? 2 : 1;
}

// Outputs the value kernels (dense forward, LSTM gates) sum at a time along a row of W' (a divisor of
// `rows`): 8 in double, 16 in float. gcc 12 -O3 keeps these sums scalar; blocks as wide as the layer,
// which it vectorises, made the HCCI model 1.03-1.15x slower (interleaved timing, docs/performance.md).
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

}  // namespace

void emit_model(const ModelIR& ir, const EmitInfo& info, FileSet& out) {
    const Precision p = ir.precision;
    data d = common_data(ir, info);
    d.set("nu", std::to_string(ir.nu));
    d.set("ny", std::to_string(ir.ny));
    d.set("nv", std::to_string(ir.nv));
    d.set("nx", std::to_string(ir.nx));
    d.set("parameter_count", std::to_string(ir.parameter_count));
    // (a line of the header comment, or nothing: an empty section would leave an empty line)
    std::string note;
    if (ir.flushed_negligible > 0)
        note += "\n * " + std::to_string(ir.flushed_negligible) +
                " of the parameters are below 2^-64 of their layer's largest parameter and are stored as 0\n"
                " * (weights of dead units: their products are subnormal in float, and on x86 every multiply with a\n"
                " * subnormal operand takes a microcode assist; against the layer's largest term they are far below\n"
                " * double's resolution).";
    if (ir.flushed_subnormals > 0)
        note += "\n * " + std::to_string(ir.flushed_subnormals) + " of the parameters are below the smallest normal " +
                (p == Precision::Float ? "float" : "double") +
                " and are stored as 0: on x86\n"
                " * every multiply with a subnormal operand takes a microcode assist, and none of them changes a sum by\n"
                " * more than that smallest normal number times its input.";
    d.set("subnormal_note", note);
    d.set("max_width", std::to_string(ir.max_width));
    d.set("max_jac_cells", std::to_string(ir.max_jac_cells));
    d.set("reseed", ir.reseed_layer >= 0);
    d.set("reseed_layer", std::to_string(ir.reseed_layer));
    d.set("reseed_width", std::to_string(ir.reseed_width));
    d.set("reseed_cols", std::to_string(ir.reseed_cols));

    std::vector<double> inv_scale;
    for (double s : ir.input_scale) inv_scale.push_back(1.0 / s);
    d.set("input_offset", c_list(ir.input_offset, p));
    d.set("input_inv_scale", c_list(inv_scale, p));
    d.set("output_offset", c_list(ir.output_offset, p));
    d.set("output_scale", c_list(ir.output_scale, p));

    // Activations used, so that only their functions are emitted (no unused static functions).
    for (const char* k : {"linear", "tanh", "sigmoid", "relu", "elu", "softplus", "hard_sigmoid"}) d.set(std::string("use_") + k, false);
    d.set("use_skip_zero_inputs", false);

    // Layer blocks, and the calls that chain them with two ping-pong buffers: a/b for the values (step),
    // Ta/Tb for the (value | Jacobian) rows (step_jac); the re-seed layer's rows go aside into Jh, and a
    // seeded layer reads plain values from `seed`.
    data layers{data::type::list};
    // The Jacobian calls in three parts: the lead block's (with the LSTM after it handled by the template),
    // the middle, and the trail block's (docs/performance.md, "The Jacobian cache"). The blocks' value
    // calls read `seed` and chain through a/b, each ReLU layer's on/off pattern added to the block's key.
    const bool lead_cache = ir.lead_end > 0, trail_cache = ir.trail_block;
    data lead_layers{data::type::list}, mid_layers{data::type::list}, trail_layers{data::type::list};
    std::string key_in = "seed";  // the value buffer the next block layer reads
    d.set("use_cache_b", false);  // a block of two layers or more chains through b as well
    std::string architecture = std::to_string(ir.nv);
    bool in_a = true;          // the current activation lives in buffer a (else b)
    std::string t_cur = "Ta";  // the buffer holding the current (value | Jacobian) rows
    int cols = ir.nv;
    for (const LayerIR& l : ir.layers) {
        const std::string in_buf = in_a ? "a" : "b", out_buf = in_a ? "b" : "a";
        const std::string t_out = l.index == ir.reseed_layer ? "Jh" : t_cur == "Ta" ? "Tb" : "Ta";
        data ld = common_data(ir, info);
        ld.set("index", std::to_string(l.index));
        ld.set("in", std::to_string(l.in));
        ld.set("out", std::to_string(l.out));
        const std::string fn = ir.name + "_l" + std::to_string(l.index);
        ld.set("skip_zero_inputs", l.skip_zero_inputs);
        ld.set("skip_zero_values", l.skip_zero_values);
        if (l.skip_zero_inputs || l.skip_zero_values) d.set("use_skip_zero_inputs", true);
        data layer_entry;
        std::string jac_call;
        if (l.kind == Layer::Kind::Dense) {
            d.set("use_" + activation_name(l.activation.kind), true);
            ld.set("cols", std::to_string(l.jac_cols_in));
            ld.set("seeded", l.seeded);
            ld.set("row_block", std::to_string(row_block(ir, l.out)));
            ld.set("value_block", std::to_string(value_block(ir, l.out)));
            ld.set("seed_text", l.index == 0 ? std::string("the normalised network inputs")
                                             : "h, the outputs of layer " + std::to_string(ir.reseed_layer));
            ld.set("weights_t", c_rows(transposed(l.weights), p));
            if (l.seeded) ld.set("weights", c_rows(l.weights, p));
            ld.set("bias", c_list(l.bias, p));
            ld.set("activation_call", activation_call(ir, l.activation));
            ld.set("activation_text", activation_text(l.activation));
            layer_entry.set("kernel", render_template("dense_layer.c.mustache", ld));
            layer_entry.set("forward_call", fn + "_forward(" + in_buf + ", " + out_buf + ");");
            if (l.seeded && l.index > 0 && !trail_cache)
                jac_call = "for (i = 0; i < " + ir.name_upper + "_RESEED_W; ++i) /* re-seed: the values of h */\n"
                           "        seed[i] = Jh[i * (" + ir.name_upper + "_RESEED_COLS + 1)];\n    ";
            jac_call += fn + "_forward_jac(" + (l.seeded ? "seed" : t_cur) + ", " + t_out + ");";
            architecture += " -> dense " + std::to_string(l.out) + " " + activation_text(l.activation);
        } else {
            ld.set("units", std::to_string(l.units));
            ld.set("state_offset", std::to_string(l.state_offset));
            ld.set("cols_in", std::to_string(l.jac_cols_in));
            ld.set("cols", std::to_string(l.jac_cols_out));
            std::string order;
            for (const auto& g : l.spec_gate_order) order += (order.empty() ? "" : ", ") + g;
            ld.set("gate_order_text", order);
            ld.set("input_weights_t", c_rows(transposed(l.input_weights), p));
            ld.set("value_block", std::to_string(value_block(ir, 4 * l.units)));
            ld.set("recurrent_weights", c_rows(l.recurrent_weights, p));
            ld.set("bias", c_list(l.lstm_bias, p));
            ld.set("updated", l.output_updated_hidden);
            ld.set("lead_cached", lead_cache && l.index == ir.lead_end);
            ld.set("row_block", std::to_string(row_block(ir, 4 * l.units)));
            ld.set("output_text", l.output_updated_hidden ? "the updated hidden state h(k)" : "the previous hidden state h(k-1)");
            const std::string NAMEL = ir.name_upper + "_L" + std::to_string(l.index);
            ld.set("output_source", l.output_updated_hidden ? "(x_next + " + NAMEL + "_X0 + " + NAMEL + "_H)" : std::string("h"));
            layer_entry.set("kernel", render_template("lstm_layer.c.mustache", ld));
            layer_entry.set("forward_call", fn + "_forward(" + in_buf + ", x, x_next, " + out_buf + ");");
            jac_call = fn + "_forward_jac(" + t_cur + ", x, x_next, " + t_out + ", A, B);";
            architecture += " -> LSTM " + std::to_string(l.units);
        }
        layer_entry.set("jac_call", jac_call);
        layers.push_back(layer_entry);
        const bool in_lead = lead_cache && l.index < ir.lead_end;
        const bool in_trail = trail_cache && l.index > ir.reseed_layer;
        if (in_lead || in_trail) {
            if (l.index == 0 || l.index == ir.reseed_layer + 1) key_in = "seed";
            const std::string key_out = key_in == "a" ? "b" : "a";
            data e;
            e.set("jac_call", jac_call);
            std::string call = fn + "_forward(" + key_in + ", " + key_out + ");";
            if (l.activation.kind == Activation::Kind::Relu)
                call += "\n            " + ir.name + "_relu_key(" + key_out + ", " + std::to_string(l.out) + ", key, &bit);";
            e.set("value_call", call);
            (in_lead ? lead_layers : trail_layers).push_back(e);
            if (key_out == "b") d.set("use_cache_b", true);
            key_in = key_out;
            if (in_lead && l.index + 1 == ir.lead_end) {
                d.set("lead_values", key_out);
                d.set("lead_t_in", t_out);
            }
            if (in_trail) d.set("trail_values", key_out);
        } else if (lead_cache && l.index == ir.lead_end) {
            d.set("lead_t_out", t_out);
        } else {
            data e;
            e.set("jac_call", jac_call);
            mid_layers.push_back(e);
        }
        in_a = !in_a;
        t_cur = t_out;
        cols = l.jac_cols_out;
    }
    d.set("layers", layers);
    d.set("lead_layers", lead_layers);
    d.set("mid_layers", mid_layers);
    d.set("trail_layers", trail_layers);
    d.set("lead_cache", lead_cache);
    d.set("trail_cache", trail_cache);
    d.set("use_cache", lead_cache || trail_cache);
    d.set("cache_blocks", std::to_string(static_cast<int>(lead_cache) + static_cast<int>(trail_cache)));
    d.set("jac_cache_entries", std::to_string(ir.jac_cache_entries));
    d.set("lead_index", std::to_string(ir.lead_end));
    d.set("lead_words", std::to_string(cache_key_words(ir.lead_relu_units)));
    d.set("lead_relu_units", std::to_string(ir.lead_relu_units));
    d.set("lead_text", ir.lead_end == 1 ? std::string("layer 0") : "layers 0.." + std::to_string(ir.lead_end - 1));
    {
        const int first = ir.reseed_layer + 1, last = static_cast<int>(ir.layers.size()) - 1;
        d.set("trail_text", first == last ? "layer " + std::to_string(first)
                                          : "layers " + std::to_string(first) + ".." + std::to_string(last));
    }
    d.set("lead_gate_rows", lead_cache ? std::to_string(4 * ir.layers[static_cast<size_t>(ir.lead_end)].units) : "0");
    d.set("trail_words", std::to_string(cache_key_words(ir.trail_relu_units)));
    d.set("trail_relu_units", std::to_string(ir.trail_relu_units));
    d.set("use_relu_key", ir.lead_relu_units > 0 || ir.trail_relu_units > 0);
    d.set("architecture", architecture);
    d.set("last_buf", in_a ? "a" : "b");
    d.set("last_jac", t_cur);
    d.set("last_cols", std::to_string(cols));
    d.set("seed_input", ir.layers.empty() || !ir.layers.front().seeded);

    data nis{data::type::list};
    for (size_t i = 0; i < ir.network_inputs.size(); ++i) {
        const auto& ni = ir.network_inputs[i];
        data e;
        e.set("position", std::to_string(i));
        e.set("source", ni.from_output ? "y_prev" : "u");
        e.set("index", std::to_string(ni.index));
        const Signal& sig = ni.from_output ? ir.outputs[ni.index] : ir.inputs[ni.index];
        e.set("description", sig.name + (ni.from_output ? "(k-1)" : "(k)") + " [" + sig.unit + "]");
        nis.push_back(e);
    }
    d.set("network_inputs", nis);
    auto signal_list = [&](const std::vector<Signal>& sigs) {
        data list{data::type::list};
        for (size_t i = 0; i < sigs.size(); ++i) {
            data e;
            e.set("index", std::to_string(i));
            e.set("signal", sigs[i].name);
            e.set("NAME_SIGNAL", upper(sigs[i].name));
            e.set("unit", sigs[i].unit);
            list.push_back(e);
        }
        return list;
    };
    d.set("inputs", signal_list(ir.inputs));
    d.set("outputs", signal_list(ir.outputs));
    out[ir.name + "_model.c"] = render_template("model.c.mustache", d);
    out[ir.name + "_model.h"] = render_template("model.h.mustache", d);
}

}  // namespace nmpcgen
