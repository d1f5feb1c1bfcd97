// Random evaluation points for model tests: states like an LSTM produces (|c| < 2, |h| < 1) and network
// inputs spread over two scaling widths around the offset (the data the network was trained on).
#pragma once

#include <random>

#include <Eigen/Dense>

#include "model_registry.hpp"
#include "pipeline.hpp"
#include "reference_model.hpp"

struct LoadedModel {
    const GeneratedModel* gen;
    nmpcgen::Spec spec;
};

inline nmpcgen::Spec load_or_die(const std::string& path) {
    nmpcgen::Diagnostics d;
    auto s = nmpcgen::load_spec(path, d);
    if (!s) throw std::runtime_error(path + ": " + d.text());
    return *s;
}

class PointSampler {
public:
    PointSampler(const nmpcgen::Spec& s, unsigned seed) : spec_(s), rng_(seed) {}
    Eigen::VectorXd state(int nx) {
        Eigen::VectorXd x(nx);
        for (int i = 0; i < nx; ++i) x(i) = uni(-0.9, 0.9);
        return x;
    }
    Eigen::VectorXd network_input() {
        const auto& sc = spec_.input_scaling;
        Eigen::VectorXd v(static_cast<Eigen::Index>(sc.offset.size()));
        for (size_t i = 0; i < sc.offset.size(); ++i) v(static_cast<Eigen::Index>(i)) = sc.offset[i] + sc.scale[i] * uni(-2, 2);
        return v;
    }
    double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }

private:
    const nmpcgen::Spec& spec_;
    std::mt19937 rng_;
};

// |a - b| / max(1, |b|), elementwise maximum
inline double max_rel_dev(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
    return ((a - b).array().abs() / b.array().abs().max(1.0)).maxCoeff();
}
