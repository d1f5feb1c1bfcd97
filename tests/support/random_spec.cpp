// Writes a random but valid spec: random numbers of dense layers before, between and after one or two
// LSTM layers, random widths, every activation, random gate orders and LSTM output modes, random
// network-input layout and scaling. Used to test generated C against the reference on many networks.
//   random_spec --seed K --name NAME --precision double|float --lstm 1|2 [--layers dense:W[:act],lstm:H,..] [--horizon N]
//               [--qp-method auto|riccati|condensed] --out FILE
// With --horizon, an mpc section is added: random weights, hard input bounds, some rate bounds, hard and
// soft output bounds, terminal weight sometimes, both globalisations.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

using json = nlohmann::json;

int main(int argc, char** argv) {
    unsigned seed = 1;
    int n_lstm = 1, horizon = 0;
    std::string name = "rnd", precision = "double", out, qp_method, layout;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string k = argv[i], v = argv[i + 1];
        if (k == "--seed") seed = static_cast<unsigned>(std::stoul(v));
        else if (k == "--name") name = v;
        else if (k == "--precision") precision = v;
        else if (k == "--lstm") n_lstm = std::stoi(v);
        else if (k == "--out") out = v;
        else if (k == "--horizon") horizon = std::stoi(v);
        else if (k == "--qp-method") qp_method = v;
        else if (k == "--layers") layout = v;  // explicit structure instead of a random one, e.g. dense:6,lstm:3  // written into mpc.solver.qp.method (default: absent = auto)
        else { std::cerr << "random_spec: unknown option " << k << "\n"; return 2; }
    }
    if (out.empty()) { std::cerr << "random_spec: --out is required\n"; return 2; }
    std::mt19937 rng(seed);
    auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
    auto pick = [&](int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng); };

    const int nu = pick(1, 3), ny = pick(1, 4);
    json spec = {{"format", "nmpcgen-spec"}, {"version", 1}, {"name", name}, {"precision", precision},
                 {"description", "random test network, seed " + std::to_string(seed)}};
    json inputs = json::array(), outputs = json::array(), net_inputs = json::array();
    for (int i = 0; i < nu; ++i) inputs.push_back({{"name", "u" + std::to_string(i)}, {"unit", "1"}, {"range", {-2.0, 2.0}}});
    for (int i = 0; i < ny; ++i) outputs.push_back({{"name", "y" + std::to_string(i)}, {"unit", "1"}, {"range", {-5.0, 5.0}}});
    // every input once, some outputs fed back, in a shuffled order
    std::vector<json> entries;
    for (int i = 0; i < nu; ++i) entries.push_back({{"source", "input"}, {"signal", "u" + std::to_string(i)}});
    for (int i = 0; i < ny; ++i) if (pick(0, 1)) entries.push_back({{"source", "output"}, {"signal", "y" + std::to_string(i)}});
    std::shuffle(entries.begin(), entries.end(), rng);
    for (auto& e : entries) net_inputs.push_back(e);
    const int nv = static_cast<int>(entries.size());
    spec["inputs"] = inputs;
    spec["outputs"] = outputs;

    auto scaling = [&](int n) {
        json off = json::array(), sc = json::array();
        for (int i = 0; i < n; ++i) { off.push_back(uni(-1, 1)); sc.push_back(uni(0.5, 2.0)); }
        return json{{"offset", off}, {"scale", sc}};
    };
    auto matrix = [&](int r, int c, double amp) {
        json data = json::array();
        for (int i = 0; i < r; ++i) {
            json row = json::array();
            for (int j = 0; j < c; ++j) row.push_back(uni(-amp, amp));
            data.push_back(row);
        }
        return json{{"shape", {r, c}}, {"data", data}};
    };
    auto vec = [&](int n, double amp) {
        json v = json::array();
        for (int i = 0; i < n; ++i) v.push_back(uni(-amp, amp));
        return v;
    };
    const json acts[] = {"linear", "tanh", "sigmoid", "relu", "softplus", json{{"type", "elu"}, {"alpha", 0.7}},
                         "elu", json{{"type", "hard_sigmoid"}, {"slope", 0.2}, {"offset", 0.5}}};
    json layers = json::array();
    int width = nv;
    // act: the activation's name, or empty for a random one
    auto dense = [&](int out_w, const std::string& act = "") {
        layers.push_back({{"type", "dense"}, {"weights", matrix(out_w, width, 1.5 / std::sqrt(width))},
                          {"bias", vec(out_w, 0.3)}, {"activation", act.empty() ? acts[pick(0, 7)] : json(act)}});
        width = out_w;
    };
    auto lstm = [&](int H) {
        std::vector<std::string> order = {"input", "forget", "cell", "output"};
        std::shuffle(order.begin(), order.end(), rng);
        layers.push_back({{"type", "lstm"}, {"units", H}, {"gate_order", order},
                          {"input_weights", matrix(4 * H, width, 1.2 / std::sqrt(width))},
                          {"recurrent_weights", matrix(4 * H, H, 1.0 / std::sqrt(H))},
                          {"bias", vec(4 * H, 0.5)},
                          {"output", pick(0, 3) ? "updated_hidden" : "previous_hidden"}});
        width = H;
    };
    if (!layout.empty()) {
        // explicit structure "dense:W[:activation],lstm:H,...": the last layer's width is the number of
        // outputs; a dense layer without an activation gets a random one
        struct Item { std::string type; int width; std::string activation; };
        std::vector<Item> items;
        std::stringstream ss(layout);
        for (std::string item; std::getline(ss, item, ',');) {
            const auto colon = item.find(':'), colon2 = item.find(':', colon == std::string::npos ? colon : colon + 1);
            items.push_back({item.substr(0, colon), colon == std::string::npos ? 0 : std::stoi(item.substr(colon + 1)),
                             colon2 == std::string::npos ? std::string() : item.substr(colon2 + 1)});
        }
        for (size_t k = 0; k < items.size(); ++k) {
            const int w = k + 1 == items.size() ? ny : items[k].width;
            if (items[k].type == "lstm") lstm(w);
            else if (items[k].type == "dense") dense(w, items[k].activation);
            else { std::cerr << "random_spec: --layers: unknown layer type \"" << items[k].type << "\"\n"; return 2; }
        }
    } else {
        for (int L = 0; L < n_lstm; ++L) {
            for (int k = pick(0, 2); k > 0; --k) dense(pick(2, 12));
            lstm(pick(1, 6));
        }
        for (int k = pick(0, 2); k > 0; --k) dense(pick(2, 12));
        dense(ny);  // output layer
    }
    spec["network"] = {{"inputs", net_inputs}, {"input_scaling", scaling(nv)}, {"output_scaling", scaling(ny)}, {"layers", layers}};
    if (horizon > 0) {
        json mo = json::array(), mi = json::array();
        for (int i = 0; i < ny; ++i) {
            json o = {{"signal", "y" + std::to_string(i)}, {"weight", uni(0.1, 2.0)}, {"reference", uni(-1, 1)}};
            const int b = pick(0, 3);  // 0 none, 1 lower, 2 upper, 3 both
            if (b & 1) o["lower"] = uni(-4, -1);
            if (b & 2) o["upper"] = uni(1, 4);
            if (b && pick(0, 1)) {
                o["soft"] = true;
                if (b & 1) { o["zl"] = uni(0.5, 5); o["Zl"] = uni(1, 50); }
                if (b & 2) { o["zu"] = uni(0.5, 5); o["Zu"] = uni(1, 50); }
            }
            mo.push_back(o);
        }
        for (int j = 0; j < nu; ++j) {
            json u = {{"signal", "u" + std::to_string(j)}, {"weight", uni(0, 0.1)}, {"reference", 0.0},
                      {"lower", uni(-2, -1)}, {"upper", uni(1, 2)}, {"rate_weight", uni(0.01, 0.5)}};
            if (pick(0, 1)) { u["rate_lower"] = -uni(0.2, 1.0); u["rate_upper"] = uni(0.2, 1.0); }
            mi.push_back(u);
        }
        spec["mpc"] = {{"horizon", horizon}, {"terminal_weight", pick(0, 1) ? uni(0.5, 2.0) : 0.0},
                       {"outputs", mo}, {"inputs", mi},
                       {"solver", {{"max_iterations", 3}, {"globalization", pick(0, 1) ? "merit_backtracking" : "fixed_step"},
                                   {"qp", {{"max_iterations", 50}, {"tolerance", precision == "float" ? 1e-6 : 1e-9}}}}}};
        // RTI's advanced-step iterations (0: classic), drawn last so that the specs' other values stay those
        // of the seed
        spec["mpc"]["solver"]["rti_preparation_iterations"] = pick(0, 2);
        // (set after all random draws, so that a spec differs from its twin of another method only here)
        if (!qp_method.empty()) spec["mpc"]["solver"]["qp"]["method"] = qp_method;
    }
    std::ofstream f(out);
    f << spec.dump(1) << "\n";
    return f ? 0 : 1;
}
