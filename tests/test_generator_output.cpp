// The nmpcgen command: deterministic output, nothing written on error, a nonzero exit, clear messages.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

struct CommandResult {
    int code;
    std::string output;  // stdout and stderr
};

CommandResult run(const std::string& args) {
    const std::string cmd = std::string(NMPCGEN_BINARY) + " " + args + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    std::string out;
    std::array<char, 4096> buf{};
    while (size_t n = fread(buf.data(), 1, buf.size(), p)) out.append(buf.data(), n);
    const int status = pclose(p);
    return {WEXITSTATUS(status), out};
}

std::string read(const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
}

fs::path temp_dir(const std::string& name) {
    fs::path d = fs::temp_directory_path() / ("nmpcgen_test_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
}

const std::string kHcci = std::string(NMPCGEN_SOURCE_DIR) + "/specs/hcci.json";

}  // namespace

TEST(GenerateCommand, WritesTheModelSourcesAndACMakeFile) {
    const fs::path d = temp_dir("ok");
    const CommandResult r = run("generate " + kHcci + " -o " + (d / "out").string());
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_TRUE(fs::exists(d / "out" / "hcci_model.c"));
    EXPECT_TRUE(fs::exists(d / "out" / "hcci_model.h"));
    EXPECT_TRUE(fs::exists(d / "out" / "CMakeLists.txt"));
    EXPECT_NE(read(d / "out" / "CMakeLists.txt").find("add_library(hcci_nmpc STATIC"), std::string::npos);
    fs::remove_all(d);
}

TEST(GenerateCommand, OutputIsDeterministic) {
    const fs::path d = temp_dir("det");
    ASSERT_EQ(run("generate " + kHcci + " -o " + (d / "a").string() + " -q").code, 0);
    ASSERT_EQ(run("generate " + kHcci + " -o " + (d / "b").string() + " -q").code, 0);
    for (const auto& e : fs::directory_iterator(d / "a"))
        EXPECT_EQ(read(e.path()), read(d / "b" / e.path().filename())) << e.path().filename();
    fs::remove_all(d);
}

TEST(GenerateCommand, BadSpecWritesNothingAndExitsNonzero) {
    const fs::path d = temp_dir("bad");
    std::string text = read(kHcci);
    const std::string from = "\"name\": \"hcci\"";
    ASSERT_NE(text.find(from), std::string::npos);
    text.replace(text.find(from), from.size(), "\"name\": \"hc ci\"");
    std::ofstream(d / "bad.json") << text;
    const CommandResult r = run("generate " + (d / "bad.json").string() + " -o " + (d / "out").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.output.find("error: name: \"hc ci\" is not a C identifier"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("1 error, nothing written"), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(d / "out"));
    fs::remove_all(d);
}

TEST(GenerateCommand, ExistingOutputIsKeptWhenTheSpecIsBad) {
    const fs::path d = temp_dir("keep");
    ASSERT_EQ(run("generate " + kHcci + " -o " + (d / "out").string() + " -q").code, 0);
    const std::string before = read(d / "out" / "hcci_model.c");
    std::ofstream(d / "bad.json") << "{ not json";
    EXPECT_EQ(run("generate " + (d / "bad.json").string() + " -o " + (d / "out").string()).code, 1);
    EXPECT_EQ(read(d / "out" / "hcci_model.c"), before);
    fs::remove_all(d);
}

TEST(GenerateCommand, RefusesToReplaceAFolderWithForeignFiles) {
    const fs::path d = temp_dir("foreign");
    fs::create_directories(d / "out");
    std::ofstream(d / "out" / "notes.txt") << "mine";
    const CommandResult r = run("generate " + kHcci + " -o " + (d / "out").string());
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.output.find("holds \"notes.txt\", which nmpcgen did not write"), std::string::npos) << r.output;
    EXPECT_EQ(read(d / "out" / "notes.txt"), "mine");
    fs::remove_all(d);
}

TEST(GenerateCommand, MissingFileIsReported) {
    const CommandResult r = run("check /nonexistent/spec.json");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.output.find("cannot read spec file \"/nonexistent/spec.json\""), std::string::npos) << r.output;
}

TEST(GenerateCommand, CheckAcceptsTheRepositorySpec) {
    const CommandResult r = run("check " + kHcci);
    EXPECT_EQ(r.code, 0) << r.output;
    EXPECT_NE(r.output.find(": OK (hcci, spec hash "), std::string::npos) << r.output;
}

TEST(GenerateCommand, HelpExplainsTheCommands) {
    const CommandResult r = run("--help");
    EXPECT_EQ(r.code, 0);
    EXPECT_NE(r.output.find("generate"), std::string::npos);
    EXPECT_NE(r.output.find("docs/spec.md"), std::string::npos);
}

TEST(GenerateCommand, AutoPicksTheQpMethodFromTheSizeAndTheSoftPenalties) {
    // auto: the active set when the condensed QP has N NU <= 40 unknowns and every soft side has Z > 0
    // (with its own default iteration limit, 2 x (sides + soft sides): HCCI 2 x (39 + 21)); the
    // condensed interior point when a soft side lacks Z; Riccati above 40 unknowns
    const fs::path d = temp_dir("auto");
    auto method_of = [&](const nlohmann::json& spec, const std::string& tag) {
        const fs::path in = d / (tag + ".json"), out = d / tag;
        std::ofstream(in) << spec.dump();
        const CommandResult r = run("generate " + in.string() + " -o " + out.string() + " -q");
        EXPECT_EQ(r.code, 0) << r.output;
        const std::string h = read(out / "hcci_config.h"), c = read(out / "hcci_solver.c");
        const std::string key = "#define HCCI_QP_METHOD_NAME \"";
        const auto p = h.find(key);
        const std::string method = p == std::string::npos ? "" : h.substr(p + key.size(), h.find('"', p + key.size()) - p - key.size());
        const bool limit120 = c.find("#define NMPC_DEFAULT_QP_MAX_ITERATIONS 120\n") != std::string::npos;
        return method + (limit120 ? " 120" : "");
    };
    nlohmann::json spec = nlohmann::json::parse(read(kHcci));
    EXPECT_EQ(method_of(spec, "as_is"), "active_set 120");
    nlohmann::json linear_only = spec;
    linear_only["mpc"]["outputs"][0]["Zl"] = 0.0;
    EXPECT_EQ(method_of(linear_only, "no_Zl"), "condensed");
    nlohmann::json long_horizon = spec;
    long_horizon["mpc"]["horizon"] = 15;  // N NU = 45
    EXPECT_EQ(method_of(long_horizon, "n15"), "riccati");
    fs::remove_all(d);
}

namespace {

// The parameter tables of a spec's layer, flattened: "weights", "bias", "input_weights", "recurrent_weights"
// (a matrix is {"shape", "data": rows}, a vector a plain list)
std::vector<std::vector<double>*> layer_tables(nlohmann::json& layer, std::vector<std::vector<double>>& store) {
    const char* tables[] = {"weights", "bias", "input_weights", "recurrent_weights"};
    std::vector<std::vector<double>*> out;
    store.reserve(4);
    for (const char* t : tables) {
        if (!layer.contains(t)) continue;
        const nlohmann::json& v = layer[t].is_object() ? layer[t]["data"] : layer[t];
        store.emplace_back();
        for (const auto& e : v)
            if (e.is_array())
                for (double x : e.get<std::vector<double>>()) store.back().push_back(x);
            else
                store.back().push_back(e.get<double>());
        out.push_back(&store.back());
    }
    return out;
}

}  // namespace

TEST(GenerateCommand, StoresParametersNegligibleAgainstTheirLayerAsZero) {
    // The HCCI network was trained with weight decay: dead units' parameters decayed to 1e-22 .. 1e-42, and
    // in a float build their products with O(1) inputs are subnormal (a microcode assist on x86). Both
    // builds store every parameter below 2^-64 of its layer's largest as 0 and say how many in the model's
    // header comment. The count and the smallest parameter kept are recomputed here from the spec.
    const fs::path d = temp_dir("negligible");
    nlohmann::json spec = nlohmann::json::parse(read(kHcci));
    int expected = 0;
    double smallest_kept = 0;
    for (auto& layer : spec["network"]["layers"]) {
        std::vector<std::vector<double>> store;
        const auto tables = layer_tables(layer, store);
        double largest = 0;
        for (const auto* v : tables)
            for (double x : *v) largest = std::max(largest, std::abs(x));
        for (const auto* v : tables)
            for (double x : *v) {
                if (x == 0) continue;
                if (std::abs(x) < std::ldexp(largest, -64))
                    ++expected;
                else if (smallest_kept == 0 || std::abs(x) < smallest_kept)
                    smallest_kept = std::abs(x);
            }
    }
    EXPECT_EQ(expected, 324);  // docs/performance.md quotes this count
    auto generate = [&](const nlohmann::json& base, const std::string& precision) {
        nlohmann::json s = base;
        s["precision"] = precision;
        if (precision == "float") s["mpc"]["solver"]["qp"].erase("tolerance");  // 1e-8 is below float's reach
        const fs::path in = d / (precision + ".json"), out = d / precision;
        std::ofstream(in) << s.dump();
        const CommandResult r = run("generate " + in.string() + " -o " + out.string() + " -q");
        EXPECT_EQ(r.code, 0) << r.output;
        return read(out / "hcci_model.c");
    };
    const std::string note = " * " + std::to_string(expected) +
                             " of the parameters are below 2^-64 of their layer's largest parameter and are stored as 0";
    const std::string f = generate(spec, "float"), dbl = generate(spec, "double");
    EXPECT_NE(f.find(note), std::string::npos);
    EXPECT_NE(dbl.find(note), std::string::npos);
    // every subnormal float of the spec was among them
    EXPECT_EQ(f.find("of the parameters are below the smallest normal"), std::string::npos);
    char kept[64];  // as the generator prints it: the shortest text that reads back exactly
    for (int digits = 1; digits <= 17; ++digits) {
        std::snprintf(kept, sizeof kept, "%.*g", digits, smallest_kept);
        if (std::strtod(kept, nullptr) == smallest_kept) break;
    }
    EXPECT_NE(dbl.find(kept), std::string::npos) << kept;
    fs::remove_all(d);
}

TEST(GenerateCommand, StoresParametersThatAreSubnormalInThePrecisionAsZero) {
    // A layer whose largest parameter is itself tiny keeps its small ones against the 2^-64 rule, but a
    // float build still stores those below the smallest normal float (1.18e-38) as 0, and says how many;
    // a double build keeps them, being normal numbers there. The last (linear) layer of the HCCI spec
    // scaled by 1e-25 (largest 1.25e-25) and the output scaling by 1e25, so that the network and its test
    // vector are the same: the layer's parameters below 1.18e-13 become float-subnormal.
    const fs::path d = temp_dir("subnormal");
    nlohmann::json spec = nlohmann::json::parse(read(kHcci));
    nlohmann::json& last = spec["network"]["layers"].back();
    for (auto& row : last["weights"]["data"])
        for (auto& x : row) x = x.get<double>() * 1e-25;
    for (auto& x : last["bias"]) x = x.get<double>() * 1e-25;
    for (auto& x : spec["network"]["output_scaling"]["scale"]) x = x.get<double>() * 1e25;
    int expected = 0;
    double smallest_kept = 0;  // the smallest nonzero magnitude among them, to find in the double build
    {
        std::vector<std::vector<double>> store;
        double largest = 0;
        const auto tables = layer_tables(last, store);
        for (const auto* v : tables)
            for (double x : *v) largest = std::max(largest, std::abs(x));
        for (const auto* v : tables)
            for (double x : *v)
                if (x != 0 && std::abs(x) >= std::ldexp(largest, -64) && std::abs(x) < std::numeric_limits<float>::min()) {
                    ++expected;
                    if (smallest_kept == 0 || std::abs(x) < smallest_kept) smallest_kept = std::abs(x);
                }
    }
    ASSERT_GT(expected, 0) << "the scaled layer needs float-subnormal parameters above 2^-64 of its largest";
    auto generate = [&](const std::string& precision) {
        nlohmann::json s = spec;
        s["precision"] = precision;
        if (precision == "float") s["mpc"]["solver"]["qp"].erase("tolerance");
        const fs::path in = d / (precision + ".json"), out = d / precision;
        std::ofstream(in) << s.dump();
        const CommandResult r = run("generate " + in.string() + " -o " + out.string() + " -q");
        EXPECT_EQ(r.code, 0) << r.output;
        return read(out / "hcci_model.c");
    };
    const std::string f = generate("float"), dbl = generate("double");
    EXPECT_NE(f.find(" * " + std::to_string(expected) + " of the parameters are below the smallest normal float and are stored as 0"),
              std::string::npos);
    // no float literal of the tables is subnormal: every "...e-NNf" has NN <= 38
    for (size_t p = f.find("e-"); p != std::string::npos; p = f.find("e-", p + 2)) {
        const size_t end = f.find_first_not_of("0123456789", p + 2);
        if (end == std::string::npos || f[end] != 'f') continue;
        const std::string literal = f.substr(f.rfind(' ', p) + 1, end - f.rfind(' ', p) - 1);
        const double x = std::strtod(literal.c_str(), nullptr);
        EXPECT_TRUE(x == 0 || std::abs(x) >= std::numeric_limits<float>::min()) << literal;
    }
    EXPECT_EQ(dbl.find("of the parameters are below the smallest normal"), std::string::npos);
    char kept[64];  // as the generator prints it: the shortest text that reads back exactly
    for (int digits = 1; digits <= 17; ++digits) {
        std::snprintf(kept, sizeof kept, "%.*g", digits, smallest_kept);
        if (std::strtod(kept, nullptr) == smallest_kept) break;
    }
    EXPECT_NE(dbl.find(kept), std::string::npos) << kept;
    fs::remove_all(d);
}
