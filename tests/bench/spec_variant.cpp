// Writes a variant of a spec for the benchmark: another name, horizon, QP method, precision, Jacobian cache or
// line-search limit, the network and everything else unchanged; or, with --wide D:H, the network replaced by
// dense D (ReLU) -> LSTM(H) -> dense D (ReLU) -> linear outputs with seeded uniform (Glorot) weights, its
// interface (network inputs, scalings) kept: a larger network of the same plant, for timing only.
//   spec_variant --in SPEC --out FILE --name NAME [--horizon N] [--qp-method auto|riccati|condensed|active_set]
//                [--qp-max-iterations n] [--max-line-search-steps n]
//                [--precision double|float] [--jacobian-cache true|false] [--wide D:H]
//                [--rti-preparation-iterations k]
#include <fstream>
#include <cmath>
#include <iostream>
#include <random>
#include <string>

#include <nlohmann/json.hpp>

using json = nlohmann::json;

int main(int argc, char** argv) {
    std::string in, out, name, method, precision, jacobian_cache, wide;
    int horizon = 0, qp_max_iterations = 0, max_line_search_steps = 0, rti_preparation_iterations = -1;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string k = argv[i], v = argv[i + 1];
        if (k == "--in") in = v;
        else if (k == "--out") out = v;
        else if (k == "--name") name = v;
        else if (k == "--horizon") horizon = std::stoi(v);
        else if (k == "--qp-method") method = v;
        else if (k == "--precision") precision = v;
        else if (k == "--qp-max-iterations") qp_max_iterations = std::stoi(v);
        else if (k == "--jacobian-cache") jacobian_cache = v;
        else if (k == "--max-line-search-steps") max_line_search_steps = std::stoi(v);
        else if (k == "--wide") wide = v;
        else if (k == "--rti-preparation-iterations") rti_preparation_iterations = std::stoi(v);
        else { std::cerr << "spec_variant: unknown option " << k << "\n"; return 2; }
    }
    if (in.empty() || out.empty() || name.empty()) {
        std::cerr << "spec_variant: --in, --out and --name are required\n";
        return 2;
    }
    std::ifstream f(in);
    json spec = json::parse(f);
    spec["name"] = name;
    spec["description"] = "benchmark variant of " + in;
    if (!spec.contains("mpc")) { std::cerr << "spec_variant: " << in << " has no mpc section\n"; return 1; }
    json& mpc = spec["mpc"];
    if (horizon > 0) {
        mpc["horizon"] = horizon;
        // a per-stage reference of the old length does not fit the new horizon: its first value holds
        for (json& o : mpc["outputs"])
            if (o.contains("reference") && o["reference"].is_array() && o["reference"].size() > 1)
                o["reference"] = json::array({o["reference"][0]});
    }
    if (!method.empty()) mpc["solver"]["qp"]["method"] = method;
    if (!jacobian_cache.empty()) mpc["solver"]["jacobian_cache"] = jacobian_cache == "true";
    if (qp_max_iterations > 0) mpc["solver"]["qp"]["max_iterations"] = qp_max_iterations;
    if (rti_preparation_iterations >= 0) mpc["solver"]["rti_preparation_iterations"] = rti_preparation_iterations;
    if (max_line_search_steps > 0) mpc["solver"]["max_line_search_steps"] = max_line_search_steps;
    if (!precision.empty()) {
        spec["precision"] = precision;
        // a double spec's QP tolerance (HCCI: 1e-8) is below float's reach: float takes the validator's
        // float default (docs/spec.md, qp.tolerance)
        if (precision == "float") mpc["solver"]["qp"].erase("tolerance");
    }
    if (!wide.empty()) {
        const auto colon = wide.find(':');
        const int d = std::stoi(wide.substr(0, colon)), h = std::stoi(wide.substr(colon + 1));
        const int nv = static_cast<int>(spec["network"]["inputs"].size()), ny = static_cast<int>(spec["outputs"].size());
        std::mt19937 rng(20261223u);
        auto matrix = [&](int r, int c) {
            const double a = std::sqrt(6.0 / (r + c));
            std::uniform_real_distribution<double> u(-a, a);
            json data = json::array();
            for (int i = 0; i < r; ++i) {
                json row = json::array();
                for (int j = 0; j < c; ++j) row.push_back(u(rng));
                data.push_back(row);
            }
            return json{{"shape", {r, c}}, {"data", data}};
        };
        auto bias = [&](int n) {
            std::uniform_real_distribution<double> u(-0.1, 0.1);
            json b = json::array();
            for (int i = 0; i < n; ++i) b.push_back(u(rng));
            return b;
        };
        json layers = json::array();
        layers.push_back({{"type", "dense"}, {"weights", matrix(d, nv)}, {"bias", bias(d)}, {"activation", "relu"}});
        layers.push_back({{"type", "lstm"}, {"units", h}, {"gate_order", {"input", "forget", "cell", "output"}},
                          {"input_weights", matrix(4 * h, d)}, {"recurrent_weights", matrix(4 * h, h)}, {"bias", bias(4 * h)},
                          {"output", "updated_hidden"}});
        layers.push_back({{"type", "dense"}, {"weights", matrix(d, h)}, {"bias", bias(d)}, {"activation", "relu"}});
        layers.push_back({{"type", "dense"}, {"weights", matrix(ny, d)}, {"bias", bias(ny)}, {"activation", "linear"}});
        spec["network"]["layers"] = layers;
        spec.erase("test_vectors");  // the outputs of the old weights
        spec["description"] = "benchmark network " + wide + " with seeded random weights, interface of " + in;
    }
    std::ofstream o(out);
    o << spec.dump(1) << "\n";
    return o ? 0 : 1;
}
