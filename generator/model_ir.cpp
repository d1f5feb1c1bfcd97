#include "model_ir.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

namespace nmpcgen {
namespace {

int gate_block(const std::vector<std::string>& order, const char* gate) {
    for (size_t i = 0; i < order.size(); ++i) if (order[i] == gate) return static_cast<int>(i);
    return -1;  // unreachable after validation
}

// Rows of a gate-stacked matrix (or vector) rearranged so the blocks are input, forget, cell, output.
Matrix reorder_rows(const Matrix& m, const std::vector<std::string>& order, int units) {
    static const char* canonical[4] = {"input", "forget", "cell", "output"};
    Matrix r = m;
    for (int g = 0; g < 4; ++g) {
        const int src = gate_block(order, canonical[g]);
        for (int k = 0; k < units; ++k)
            for (int c = 0; c < m.cols; ++c)
                r.data[static_cast<size_t>(g * units + k) * m.cols + c] = m.at(src * units + k, c);
    }
    return r;
}

// Multiply-adds of the Jacobian propagation through the (dense) layers after layer `first`, the chain
// rule at the end included, when re-seeding after layer r >= first (r < 0: no re-seeding).
long dense_jac_cost(const ModelIR& ir, int first, int r) {
    const int cols = ir.layers[static_cast<size_t>(first)].jac_cols_out;  // [v|x] columns after `first`
    const int w = r >= 0 ? ir.layers[static_cast<size_t>(r)].out : 0;      // columns after the re-seed
    long cost = r >= 0 ? static_cast<long>(ir.ny) * w * cols : 0;           // (dy/dh)(dh/d[v|x])
    for (int i = first + 1; i < static_cast<int>(ir.layers.size()); ++i) {
        const LayerIR& l = ir.layers[static_cast<size_t>(i)];
        const int c = r < 0 || i <= r ? cols : i == r + 1 ? 1 : w;  // seeded: J = diag(act') W
        cost += static_cast<long>(l.out) * l.in * c;
    }
    return cost;
}

// Re-seeding. Forward mode costs (columns carried) x (multiply-adds of the layer) per layer. The dense
// layers after the last LSTM depend on [v|x] only through the output h of the layer before them, so
// dh/d[v|x] can be kept aside, the later layers seeded with the identity on h (width(h) columns instead
// of NV + NX; the first of them then needs no product at all: J = diag(act') W) and J_y = (dy/dh)(dh/d[v|x])
// formed once at the end. It pays when h is narrower than the columns it carries: HCCI's LSTM(4) carries
// 13, and 4 -> 32 -> 16 -> 4 follow. Candidates are the last LSTM and the dense layers after it (only dense
// layers may follow: an LSTM after the point would need its own state columns again); the cheapest wins,
// and none is used unless it saves work.
void choose_reseed(ModelIR& ir) {
    const int n = static_cast<int>(ir.layers.size());
    int first = -1;  // the last LSTM (there always is one after validation)
    for (int i = 0; i < n; ++i)
        if (ir.layers[static_cast<size_t>(i)].kind == Layer::Kind::Lstm) first = i;
    if (first < 0) return;
    long best = dense_jac_cost(ir, first, -1);
    for (int r = first; r + 1 < n; ++r) {
        const LayerIR& l = ir.layers[static_cast<size_t>(r)];
        if (l.out >= l.jac_cols_out) continue;
        const long cost = dense_jac_cost(ir, first, r);
        if (cost < best) {
            best = cost;
            ir.reseed_layer = r;
        }
    }
    if (ir.reseed_layer < 0) return;
    const LayerIR& seed = ir.layers[static_cast<size_t>(ir.reseed_layer)];
    ir.reseed_width = seed.out;
    ir.reseed_cols = seed.jac_cols_out;
    for (int i = ir.reseed_layer + 1; i < n; ++i) {
        LayerIR& l = ir.layers[static_cast<size_t>(i)];
        l.seeded = i == ir.reseed_layer + 1;
        l.jac_cols_in = l.jac_cols_out = seed.out;
    }
}

bool piecewise_linear(const LayerIR& l) {
    return l.kind == Layer::Kind::Dense &&
           (l.activation.kind == Activation::Kind::Relu || l.activation.kind == Activation::Kind::Linear);
}

int relu_units(const LayerIR& l) { return l.activation.kind == Activation::Kind::Relu ? l.out : 0; }

// The piecewise-linear blocks whose Jacobians the generated code caches (ModelIR::lead_end, trail_block).
void choose_cached_blocks(ModelIR& ir) {
    const int n = static_cast<int>(ir.layers.size());
    int a = 0;
    while (a < n && piecewise_linear(ir.layers[static_cast<size_t>(a)])) ++a;
    if (a > 0 && a < n && ir.layers[static_cast<size_t>(a)].kind == Layer::Kind::Lstm) {
        ir.lead_end = a;
        for (int i = 0; i < a; ++i) ir.lead_relu_units += relu_units(ir.layers[static_cast<size_t>(i)]);
    }
    if (ir.reseed_layer < 0) return;
    const auto first = ir.layers.begin() + ir.reseed_layer + 1;
    ir.trail_block = std::all_of(first, ir.layers.end(), piecewise_linear);
    for (auto l = first; l != ir.layers.end() && ir.trail_block; ++l) ir.trail_relu_units += relu_units(*l);
}

// Sets to 0 the parameters of a layer that are negligible against its largest one, |p| < 2^-64 max |p|
// over the layer's weights, recurrent weights and biases together, and returns how many there were.
// Training with weight decay leaves parameters that decayed towards 0, down to 1e-42: the HCCI spec has 324
// below 2^-64 of their layer's largest (0.66 .. 1.4), up to 4e-22, mostly in dead units (6 in layer 2,
// 2 in layer 5) and in the weights that read them; 204 are subnormal floats. In a float build the
// products of the normal ones with O(1) inputs are subnormal, the dead units' outputs too, and every
// multiply with one was a microcode assist on x86: the float step with Jacobians took 1.33x the time of
// the flushed one, the forward pass 1.45x (measured, interleaved). A term 2^-64 below the layer's largest coefficient is 2^-11
// below double's resolution of a sum that large, and the outputs the next layers make of such a unit are
// as small; the double build gets the same network, its HCCI loop the same results and instruction count.
int flush_negligible(const std::vector<std::vector<double>*>& tables) {
    double largest = 0;
    for (const std::vector<double>* v : tables)
        for (double x : *v)
            if (std::abs(x) > largest) largest = std::abs(x);
    const double below = std::ldexp(largest, -64);
    int n = 0;
    for (std::vector<double>* v : tables)
        for (double& x : *v)
            if (x != 0 && std::abs(x) < below) {
                x = 0;
                ++n;
            }
    return n;
}

// Sets the parameters whose magnitude is below the smallest normal number of the precision to 0 and
// returns how many there were (after flush_negligible: those of layers whose largest parameter is itself
// below 2^64 times that number). The HCCI spec, trained in float32, holds 204 such parameters for float
// (down to 1.3e-42); in a float build each one made every multiply with it a microcode assist on x86,
// and the forward pass took 1.8x the time of the flushed one (measured). A product with one changes no
// sum by more than 1.18e-38 times the input, far below float's resolution of any sum it enters.
int flush_subnormals(std::vector<double>& v, Precision p) {
    const double smallest = p == Precision::Float ? static_cast<double>(std::numeric_limits<float>::min())
                                                  : std::numeric_limits<double>::min();
    int n = 0;
    for (double& x : v)
        if (x != 0 && std::abs(x) < smallest) {
            x = 0;
            ++n;
        }
    return n;
}

}  // namespace

ModelIR build_model_ir(const Spec& s) {
    ModelIR ir;
    ir.name = s.name;
    ir.name_upper = s.name;
    for (char& c : ir.name_upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    ir.precision = s.precision;
    ir.nu = static_cast<int>(s.inputs.size());
    ir.ny = static_cast<int>(s.outputs.size());
    ir.nv = static_cast<int>(s.network_inputs.size());
    ir.inputs = s.inputs;
    ir.outputs = s.outputs;
    for (const auto& ni : s.network_inputs)
        ir.network_inputs.push_back({ni.source == NetworkInput::Source::Output, ni.index});
    ir.input_offset = s.input_scaling.offset;
    ir.input_scale = s.input_scaling.scale;
    ir.output_offset = s.output_scaling.offset;
    ir.output_scale = s.output_scaling.scale;

    int width = ir.nv, cols = ir.nv, nx = 0;
    ir.max_width = width;
    for (size_t i = 0; i < s.layers.size(); ++i) {
        const Layer& L = s.layers[i];
        LayerIR l;
        l.kind = L.kind;
        l.index = static_cast<int>(i);
        l.in = width;
        l.jac_cols_in = cols;
        if (L.kind == Layer::Kind::Dense) {
            l.out = L.weights.rows;
            l.weights = L.weights;
            l.bias = L.bias;
            l.activation = L.activation;
            ir.parameter_count += L.weights.rows * L.weights.cols + static_cast<int>(L.bias.size());
        } else {
            l.units = L.units;
            l.out = L.units;
            l.state_offset = nx;
            nx += 2 * L.units;
            cols = ir.nv + nx;
            l.input_weights = reorder_rows(L.input_weights, L.gate_order, L.units);
            l.recurrent_weights = reorder_rows(L.recurrent_weights, L.gate_order, L.units);
            Matrix b{4 * L.units, 1, L.lstm_bias};
            l.lstm_bias = reorder_rows(b, L.gate_order, L.units).data;
            l.output_updated_hidden = L.output_updated_hidden;
            l.spec_gate_order = L.gate_order;
            ir.parameter_count += 4 * L.units * (L.input_weights.cols + L.units + 1);
        }
        const std::vector<std::vector<double>*> tables = {&l.weights.data, &l.bias, &l.input_weights.data,
                                                          &l.recurrent_weights.data, &l.lstm_bias};
        ir.flushed_negligible += flush_negligible(tables);
        for (std::vector<double>* v : tables) ir.flushed_subnormals += flush_subnormals(*v, ir.precision);
        l.jac_cols_out = cols;
        width = l.out;
        ir.max_width = std::max(ir.max_width, width);
        ir.layers.push_back(l);
    }
    ir.nx = nx;
    // The columns of v are those of the normalised inputs (B and D are scaled once at the end), so a dense
    // first layer starts from the identity like the layer after the re-seed point.
    if (!ir.layers.empty() && ir.layers.front().kind == Layer::Kind::Dense) ir.layers.front().seeded = true;
    choose_reseed(ir);
    choose_cached_blocks(ir);
    // After the re-seed choice: a seeded layer reads plain values, not rows of T_in, and has nothing to skip.
    for (size_t i = 1; i < ir.layers.size(); ++i) {
        const LayerIR& prev = ir.layers[i - 1];
        LayerIR& l = ir.layers[i];
        const bool after_relu = prev.kind == Layer::Kind::Dense && prev.activation.kind == Activation::Kind::Relu;
        // both precisions: float had been left out (7 % fewer instructions, no time saved) while the dead
        // units' subnormal products hid it; with them stored as 0 its step with Jacobians takes 0.8x the time
        l.skip_zero_inputs = !l.seeded && after_relu;
        l.skip_zero_values = after_relu;
    }
    // The ping-pong buffers hold (value | Jacobian) rows of every layer but the re-seed layer's (kept
    // aside), and (v | identity) when the first layer is an LSTM; an LSTM also holds its 4*units gate
    // pre-activations in the kernel's own locals.
    ir.max_jac_cells = ir.layers.empty() || ir.layers.front().seeded ? 0 : ir.nv * (ir.nv + 1);
    for (const LayerIR& l : ir.layers)
        if (l.index != ir.reseed_layer) ir.max_jac_cells = std::max(ir.max_jac_cells, l.out * (l.jac_cols_out + 1));
    return ir;
}

}  // namespace nmpcgen
