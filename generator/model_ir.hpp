// Stage 3 of the pipeline: the validated Spec lowered to what the emitters need: sizes, state layout,
// Jacobian column layout, gate blocks in one canonical order. No text here, only numbers.
#pragma once

#include <string>
#include <vector>

#include "spec.hpp"

namespace nmpcgen {

// Jacobian columns are ordered [network inputs v (NV) | model state x (NX)]. A layer's activations depend
// only on v and on the states of the LSTM layers before and including it, so each layer carries only
// `jac_cols` columns: NV before the first LSTM, NV + (states so far) after each LSTM.
// After the re-seed point (ModelIR::reseed_layer) the columns are instead the re-seed layer's outputs h:
// the layers there carry dh'/dh, and the model chains (dy/dh)(dh/d[v|x]) once at the end.
struct LayerIR {
    Layer::Kind kind = Layer::Kind::Dense;
    int index = 0;       // position in network.layers
    int in = 0, out = 0; // activation widths
    int jac_cols_in = 0, jac_cols_out = 0;
    // a dense layer whose inputs are the columns (the first layer, or the first after the re-seed point):
    // its J_in is the identity and is not stored
    bool seeded = false;
    // not seeded, and the previous layer is a dense ReLU: many of this layer's inputs are exactly zero, with
    // an all-zero Jacobian row, and the Jacobian kernel sums only the others
    bool skip_zero_inputs = false;
    // the previous layer is a dense ReLU: the value kernel (forward pass, any precision) skips the inputs
    // that are exactly zero; its weights are read along rows of W', with no gathers
    bool skip_zero_values = false;
    // dense
    Matrix weights;
    std::vector<double> bias;
    Activation activation;
    // lstm: gate blocks reordered to input, forget, cell, output (rows g*units .. g*units+units-1)
    int units = 0;
    int state_offset = 0;  // c at x[state_offset .. +units), h at x[state_offset+units .. +2*units)
    Matrix input_weights, recurrent_weights;
    std::vector<double> lstm_bias;
    bool output_updated_hidden = true;
    std::vector<std::string> spec_gate_order;  // as written in the spec, for comments
};

struct NetworkInputIR {
    bool from_output = false;  // false: u_k[index]; true: y_{k-1}[index]
    int index = 0;
};

struct ModelIR {
    std::string name;        // C prefix, e.g. "hcci"
    std::string name_upper;  // macro prefix, e.g. "HCCI"
    Precision precision = Precision::Double;
    int nu = 0, ny = 0, nv = 0, nx = 0;
    int max_width = 0;      // widest activation vector
    int max_jac_cells = 0;  // largest width * (jac_cols + 1) of the (value | Jacobian) ping-pong buffers
    // Re-seed point: the Jacobian of layer `reseed_layer`'s output h (reseed_width x reseed_cols columns of
    // [v|x]) is kept aside and the layers after it propagate d/dh instead (reseed_width columns). -1: none.
    int reseed_layer = -1, reseed_width = 0, reseed_cols = 0;
    std::vector<Signal> inputs, outputs;  // names, units and nominal ranges
    std::vector<NetworkInputIR> network_inputs;
    std::vector<double> input_offset, input_scale;    // x_n = (x - offset) / scale
    std::vector<double> output_offset, output_scale;  // y = offset + scale * y_n
    std::vector<LayerIR> layers;
    int parameter_count = 0;  // learnable parameters (weights + biases)
    // parameters that are subnormal in the build's precision, stored as 0 (build_model_ir): float32
    // training leaves weights of dead units at 1e-40 and below, and on x86 every multiply with a
    // subnormal operand takes a microcode assist
    int flushed_subnormals = 0;
    // parameters below 2^-64 of their layer's largest, stored as 0 in both precisions (build_model_ir):
    // dead units' weights, whose products are subnormal in float
    int flushed_negligible = 0;
    // Piecewise-linear blocks (docs/performance.md, "The Jacobian cache"). A run of dense ReLU/linear layers
    // that starts from the identity has a Jacobian that depends only on which ReLU units are on, so the
    // generated code can keep the Jacobians of recent on/off patterns and skip their products.
    // Lead block: layers [0, lead_end) are dense ReLU/linear and layer lead_end is the first LSTM; the
    // cached quantity is that LSTM's gate Jacobian in the v columns (4 units x NV). 0: no lead block.
    int lead_end = 0, lead_relu_units = 0;
    // Trail block: every layer after the re-seed point is dense ReLU/linear; the cached quantity is
    // dy_n/dh (NY x reseed_width).
    bool trail_block = false;
    int trail_relu_units = 0;
    int jac_cache_entries = 4;  // per block; measured hit rates on the HCCI loop in docs/performance.md
};

ModelIR build_model_ir(const Spec& validated_spec);

// Key words (32 bits of on/off each, at least one) for a block with `relu_units` ReLU units.
inline int cache_key_words(int relu_units) { return relu_units > 32 ? (relu_units + 31) / 32 : 1; }

}  // namespace nmpcgen
