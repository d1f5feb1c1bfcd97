#include "model_ir.hpp"

#include <algorithm>
#include <cctype>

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
    ir.max_jac_cells = width * cols;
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
        l.jac_cols_out = cols;
        width = l.out;
        ir.max_width = std::max(ir.max_width, width);
        // an LSTM also holds its 4*units gate pre-activations; those live in the kernel's own locals
        ir.max_jac_cells = std::max(ir.max_jac_cells, width * cols);
        ir.layers.push_back(l);
    }
    ir.nx = nx;
    return ir;
}

}  // namespace nmpcgen
