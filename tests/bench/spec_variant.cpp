// Writes a variant of a spec for the benchmark: another name, horizon, QP method, precision, Jacobian cache or
// line-search limit, the network and everything else unchanged.
//   spec_variant --in SPEC --out FILE --name NAME [--horizon N] [--qp-method auto|riccati|condensed|active_set]
//                [--qp-max-iterations n] [--max-line-search-steps n]
//                [--precision double|float] [--jacobian-cache true|false]
#include <fstream>
#include <iostream>
#include <string>

#include <nlohmann/json.hpp>

using json = nlohmann::json;

int main(int argc, char** argv) {
    std::string in, out, name, method, precision, jacobian_cache;
    int horizon = 0, qp_max_iterations = 0, max_line_search_steps = 0;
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
    if (max_line_search_steps > 0) mpc["solver"]["max_line_search_steps"] = max_line_search_steps;
    if (!precision.empty()) {
        spec["precision"] = precision;
        // a double spec's QP tolerance (HCCI: 1e-8) is below float's reach: float takes the validator's
        // float default (docs/spec.md, qp.tolerance)
        if (precision == "float") mpc["solver"]["qp"].erase("tolerance");
    }
    std::ofstream o(out);
    o << spec.dump(1) << "\n";
    return o ? 0 : 1;
}
