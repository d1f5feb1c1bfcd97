// The reference implementation of the network: plain Eigen, written from the spec's own definitions and
// sharing nothing with the C templates. Templated on the scalar so Eigen's AutoDiff can differentiate it.
// Used to check embedded test vectors, by `nmpcgen verify`, by the reference solver and by the tests.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "spec.hpp"

namespace nmpcgen {

template <class S>
using VecX = Eigen::Matrix<S, Eigen::Dynamic, 1>;

class ReferenceModel {
public:
    explicit ReferenceModel(const Spec& validated_spec);

    int nx() const { return nx_; }
    int nv() const { return nv_; }
    int ny() const { return ny_; }
    int nu() const { return nu_; }

    // One cycle: state x (all LSTM c then h, layer by layer) and network input v in physical units
    // -> next state and outputs in physical units.
    template <class S>
    void step(const VecX<S>& x, const VecX<S>& v, VecX<S>& x_next, VecX<S>& y) const;

    // Network input from the manipulated inputs of cycle k and the outputs of cycle k-1.
    Eigen::VectorXd network_input(const Eigen::VectorXd& u, const Eigen::VectorXd& y_prev) const;

    // Runs a sequence of network inputs from x0; returns the outputs, one row per step.
    Eigen::MatrixXd simulate(const Eigen::VectorXd& x0, const Eigen::MatrixXd& v_rows) const;

    // Largest relative deviation |a-b| / max(1, |b|) of the spec's test vector from this model.
    double test_vector_deviation(const TestVector& tv) const;

private:
    template <class S>
    static S activate(const Activation& a, const S& x);

    struct DenseL { Eigen::MatrixXd W; Eigen::VectorXd b; Activation act; };
    struct LstmL { Eigen::MatrixXd Wi, Wr; Eigen::VectorXd b; int units; int gi, gf, gg, go; bool updated; int offset; };
    struct AnyLayer { bool lstm; DenseL d; LstmL l; };

    std::vector<AnyLayer> layers_;
    Eigen::VectorXd in_off_, in_scale_, out_off_, out_scale_;
    std::vector<std::pair<bool, int>> inputs_;  // (from_output, index)
    int nx_ = 0, nv_ = 0, ny_ = 0, nu_ = 0;
};

template <class S>
S ReferenceModel::activate(const Activation& a, const S& x) {
    using std::exp; using std::tanh; using std::log; using std::max; using std::min;
    // every branch converts to S explicitly: AutoDiff returns expression types otherwise
    switch (a.kind) {
        case Activation::Kind::Linear: return x;
        case Activation::Kind::Tanh: return S(tanh(x));
        case Activation::Kind::Sigmoid: return S(S(1) / (S(1) + exp(-x)));
        case Activation::Kind::Relu:
            if (x > S(0)) return x;
            return S(S(0) * x);
        case Activation::Kind::Elu:
            if (x > S(0)) return x;
            return S(S(a.alpha) * (exp(x) - S(1)));
        case Activation::Kind::Softplus:
            if (x > S(0)) return S(x + log(S(1) + exp(-x)));
            return S(log(S(1) + exp(x)));
        case Activation::Kind::HardSigmoid: {
            const S t = S(a.slope) * x + S(a.offset);
            if (t <= S(0)) return S(S(0) * x);
            if (t >= S(1)) return S(S(0) * x + S(1));
            return t;
        }
    }
    return x;
}

template <class S>
void ReferenceModel::step(const VecX<S>& x, const VecX<S>& v, VecX<S>& x_next, VecX<S>& y) const {
    using std::exp; using std::tanh;
    auto sigm = [](const S& z) -> S { return S(1) / (S(1) + exp(-z)); };
    VecX<S> a(nv_);
    for (int i = 0; i < nv_; ++i) a(i) = (v(i) - S(in_off_(i))) / S(in_scale_(i));
    x_next = x;
    for (const AnyLayer& L : layers_) {
        if (!L.lstm) {
            VecX<S> z = L.d.W.cast<S>() * a + L.d.b.cast<S>();
            for (int i = 0; i < z.size(); ++i) z(i) = activate(L.d.act, z(i));
            a = z;
        } else {
            const LstmL& l = L.l;
            const int H = l.units;
            VecX<S> c = x.segment(l.offset, H), h = x.segment(l.offset + H, H);
            VecX<S> z = l.Wi.cast<S>() * a + l.Wr.cast<S>() * h + l.b.cast<S>();
            VecX<S> cn(H), hn(H);
            for (int j = 0; j < H; ++j) {
                const S ig = sigm(z(l.gi * H + j)), fg = sigm(z(l.gf * H + j));
                const S gg = S(tanh(z(l.gg * H + j))), og = sigm(z(l.go * H + j));
                cn(j) = fg * c(j) + ig * gg;
                hn(j) = og * S(tanh(cn(j)));
            }
            x_next.segment(l.offset, H) = cn;
            x_next.segment(l.offset + H, H) = hn;
            a = l.updated ? hn : h;
        }
    }
    y.resize(ny_);
    for (int i = 0; i < ny_; ++i) y(i) = S(out_off_(i)) + S(out_scale_(i)) * a(i);
}

}  // namespace nmpcgen
