// Generated models compiled into a test binary register themselves here (one adapter per spec, made
// from model_adapter.cpp.in), so a test can loop over all of them and compare with the reference.
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Dense>

struct GeneratedModel {
    std::string name;       // the spec's name = C prefix
    std::string spec_path;  // the spec it was generated from
    bool is_float = false;
    int nx = 0, nv = 0, ny = 0, nu = 0;
    // All in double; the adapter converts to and from the generated precision.
    std::function<void(const Eigen::VectorXd& x, const Eigen::VectorXd& v, Eigen::VectorXd& xn, Eigen::VectorXd& y)> step;
    std::function<void(const Eigen::VectorXd& x, const Eigen::VectorXd& v, Eigen::VectorXd& xn, Eigen::VectorXd& y,
                       Eigen::MatrixXd& A, Eigen::MatrixXd& B, Eigen::MatrixXd& C, Eigen::MatrixXd& D)> step_jac;
    // step_jac_cached through one cache the adapter owns: cache_reset empties it, cache_counts gives its
    // (lookups, hits); cache_blocks is <NAME>_JAC_CACHE_BLOCKS
    std::function<void(const Eigen::VectorXd& x, const Eigen::VectorXd& v, Eigen::VectorXd& xn, Eigen::VectorXd& y,
                       Eigen::MatrixXd& A, Eigen::MatrixXd& B, Eigen::MatrixXd& C, Eigen::MatrixXd& D)> step_jac_cached;
    // step_jac_if_cached through the same cache: true with the Jacobians, false with the values alone
    std::function<bool(const Eigen::VectorXd& x, const Eigen::VectorXd& v, Eigen::VectorXd& xn, Eigen::VectorXd& y,
                       Eigen::MatrixXd& A, Eigen::MatrixXd& B, Eigen::MatrixXd& C, Eigen::MatrixXd& D)> step_jac_if_cached;
    std::function<void()> cache_reset;
    std::function<std::pair<unsigned long, unsigned long>()> cache_counts;
    int cache_blocks = 0;
    std::function<Eigen::VectorXd(const Eigen::VectorXd& u, const Eigen::VectorXd& y_prev)> network_input;
    // observe over a sequence: returns the state after each cycle (rows) from model_init
    std::function<Eigen::MatrixXd(const Eigen::MatrixXd& u, const Eigen::MatrixXd& y)> observe_sequence;
    std::function<Eigen::VectorXd(const Eigen::MatrixXd& u, const Eigen::MatrixXd& y)> warmup;
};

inline std::vector<GeneratedModel>& generated_models() {
    static std::vector<GeneratedModel> models;
    return models;
}

inline const GeneratedModel* find_generated_model(const std::string& name) {
    for (const auto& m : generated_models()) if (m.name == name) return &m;
    return nullptr;
}
