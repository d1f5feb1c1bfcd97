#include "reference_model.hpp"

#include <algorithm>

namespace nmpcgen {
namespace {
Eigen::MatrixXd to_eigen(const Matrix& m) {
    Eigen::MatrixXd e(m.rows, m.cols);
    for (int r = 0; r < m.rows; ++r)
        for (int c = 0; c < m.cols; ++c) e(r, c) = m.at(r, c);
    return e;
}
Eigen::VectorXd to_eigen(const std::vector<double>& v) {
    return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}
int position(const std::vector<std::string>& order, const char* gate) {
    return static_cast<int>(std::find(order.begin(), order.end(), gate) - order.begin());
}
}  // namespace

ReferenceModel::ReferenceModel(const Spec& s) {
    nu_ = static_cast<int>(s.inputs.size());
    ny_ = static_cast<int>(s.outputs.size());
    nv_ = static_cast<int>(s.network_inputs.size());
    for (const auto& ni : s.network_inputs) inputs_.push_back({ni.source == NetworkInput::Source::Output, ni.index});
    in_off_ = to_eigen(s.input_scaling.offset);
    in_scale_ = to_eigen(s.input_scaling.scale);
    out_off_ = to_eigen(s.output_scaling.offset);
    out_scale_ = to_eigen(s.output_scaling.scale);
    for (const Layer& L : s.layers) {
        AnyLayer a{};
        a.lstm = L.kind == Layer::Kind::Lstm;
        if (!a.lstm) {
            a.d = {to_eigen(L.weights), to_eigen(L.bias), L.activation};
        } else {
            a.l.Wi = to_eigen(L.input_weights);
            a.l.Wr = to_eigen(L.recurrent_weights);
            a.l.b = to_eigen(L.lstm_bias);
            a.l.units = L.units;
            a.l.gi = position(L.gate_order, "input");
            a.l.gf = position(L.gate_order, "forget");
            a.l.gg = position(L.gate_order, "cell");
            a.l.go = position(L.gate_order, "output");
            a.l.updated = L.output_updated_hidden;
            a.l.offset = nx_;
            nx_ += 2 * L.units;
        }
        layers_.push_back(a);
    }
}

Eigen::VectorXd ReferenceModel::network_input(const Eigen::VectorXd& u, const Eigen::VectorXd& y_prev) const {
    Eigen::VectorXd v(nv_);
    for (int i = 0; i < nv_; ++i) v(i) = inputs_[i].first ? y_prev(inputs_[i].second) : u(inputs_[i].second);
    return v;
}

Eigen::MatrixXd ReferenceModel::simulate(const Eigen::VectorXd& x0, const Eigen::MatrixXd& v_rows) const {
    Eigen::MatrixXd out(v_rows.rows(), ny_);
    Eigen::VectorXd x = x0, xn, y;
    for (Eigen::Index k = 0; k < v_rows.rows(); ++k) {
        step<double>(x, v_rows.row(k).transpose(), xn, y);
        out.row(k) = y.transpose();
        x = xn;
    }
    return out;
}

double ReferenceModel::test_vector_deviation(const TestVector& tv) const {
    Eigen::VectorXd x = Eigen::VectorXd::Zero(nx_);
    if (!tv.initial_state.empty()) x = to_eigen(tv.initial_state);
    Eigen::MatrixXd v(static_cast<Eigen::Index>(tv.inputs.size()), nv_);
    for (size_t k = 0; k < tv.inputs.size(); ++k) v.row(static_cast<Eigen::Index>(k)) = to_eigen(tv.inputs[k]).transpose();
    const Eigen::MatrixXd y = simulate(x, v);
    double worst = 0;
    for (size_t k = 0; k < tv.outputs.size(); ++k)
        for (int i = 0; i < ny_; ++i) {
            const double ref = tv.outputs[k][i];
            worst = std::max(worst, std::abs(y(static_cast<Eigen::Index>(k), i) - ref) / std::max(1.0, std::abs(ref)));
        }
    return worst;
}

}  // namespace nmpcgen
