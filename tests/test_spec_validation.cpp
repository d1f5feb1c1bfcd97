// The spec's error behaviour: each problem gets one message naming the JSON path and what is wrong,
// all problems are reported at once, and a file that is not JSON gets its line and column.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "pipeline.hpp"
#include "reference_model.hpp"

using nlohmann::json;
using namespace nmpcgen;

namespace {

// A small valid spec: u -> dense(3, tanh) -> lstm(2) -> dense(1); v = [y(k-1), u(k)].
json valid_spec() {
    return json::parse(R"({
      "format": "nmpcgen-spec", "version": 1, "name": "tiny", "precision": "double",
      "inputs":  [{"name": "u", "unit": "ms", "range": [0, 1]}],
      "outputs": [{"name": "y", "unit": "bar", "range": [0, 5]}],
      "network": {
        "inputs": [{"source": "output", "signal": "y"}, {"source": "input", "signal": "u"}],
        "input_scaling": {"offset": [2.5, 0.5], "scale": [1.0, 0.25]},
        "output_scaling": {"offset": [2.5], "scale": [1.0]},
        "layers": [
          {"type": "dense", "activation": "tanh", "bias": [0.1, 0.2, 0.3],
           "weights": {"shape": [3, 2], "data": [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]}},
          {"type": "lstm", "units": 2, "gate_order": ["input", "forget", "cell", "output"],
           "input_weights": {"shape": [8, 3], "data": [[0.1,0,0],[0,0.1,0],[0,0,0.1],[0.1,0.1,0],[0,0.1,0.1],[0.1,0,0.1],[0.2,0,0],[0,0.2,0]]},
           "recurrent_weights": {"shape": [8, 2], "data": [[0.1,0],[0,0.1],[0.1,0.1],[0,0],[0.2,0],[0,0.2],[0.1,0],[0,0.1]]},
           "bias": [0, 0, 1, 1, 0, 0, 0, 0], "output": "updated_hidden"},
          {"type": "dense", "activation": "linear", "bias": [0.0],
           "weights": {"shape": [1, 2], "data": [[1.0, -1.0]]}}
        ]
      }
    })");
}

std::vector<std::string> errors_of_text(const std::string& text) {
    Diagnostics d;
    auto spec = load_spec_text(text, d);
    EXPECT_FALSE(spec.has_value()) << "the spec was accepted";
    std::vector<std::string> out;
    for (const auto& e : d.items()) out.push_back(e.text());
    return out;
}
std::vector<std::string> errors_of(const json& j) { return errors_of_text(j.dump()); }

using Errors = std::vector<std::string>;

}  // namespace

TEST(SpecValidation, TheBaseSpecIsValid) {
    Diagnostics d;
    auto spec = load_spec_text(valid_spec().dump(), d);
    ASSERT_TRUE(spec.has_value()) << d.text();
    EXPECT_EQ(spec->layers.size(), 3u);
}

TEST(SpecValidation, NotJsonGivesLineAndColumn) {
    const Errors e = errors_of_text("{\n  \"format\": \"nmpcgen-spec\",\n  \"version\": 1,,\n}");
    ASSERT_EQ(e.size(), 1u);
    EXPECT_EQ(e[0].rfind("not valid JSON at line 3, column 16: syntax error", 0), 0u) << e[0];
}

TEST(SpecValidation, DeepNestingIsRefusedBeforeParsing) {
    // 100,000 nested arrays would overflow the stack of a recursive JSON walk (found while fuzzing)
    const std::string text = std::string(100000, '[') + std::string(100000, ']');
    EXPECT_EQ(errors_of_text(text), Errors{"not a spec: arrays and objects nested deeper than 64 levels (at line 1, column 65)"});
}

TEST(SpecValidation, WrongShapeNamesTheLayerAndBothShapes) {
    json j = valid_spec();
    j["network"]["layers"][2]["weights"] = {{"shape", {1, 3}}, {"data", {{1.0, 2.0, 3.0}}}};
    EXPECT_EQ(errors_of(j), Errors{"network.layers[2].weights: expected 1x2, got 1x3"});
}

TEST(SpecValidation, ShapeFieldMustAgreeWithData) {
    json j = valid_spec();
    j["network"]["layers"][0]["weights"]["shape"] = {3, 3};
    EXPECT_EQ(errors_of(j), Errors{"network.layers[0].weights.data: shape says 3x3, data is 3x2"});
}

TEST(SpecValidation, RaggedRows) {
    json j = valid_spec();
    j["network"]["layers"][0]["weights"]["data"][1] = {0.3};
    EXPECT_EQ(errors_of(j), Errors{"network.layers[0].weights.data[1]: row has 1 entries, row 0 has 2"});
}

TEST(SpecValidation, NonFiniteNumber) {
    // JSON has no NaN literal; a number too large for a double is how a non-finite value gets in.
    std::string text = valid_spec().dump();
    const std::string from = "\"bias\":[0.1,0.2,0.3]";
    ASSERT_NE(text.find(from), std::string::npos);
    text.replace(text.find(from), from.size(), "\"bias\":[0.1,1e999,0.3]");
    EXPECT_EQ(errors_of_text(text), Errors{"not valid JSON at line 1, column 276: number is not finite (number overflow parsing '1e999')"});
}

TEST(SpecValidation, UnknownField) {
    json j = valid_spec();
    j["network"]["layers"][1]["peephole"] = true;
    j["horizon"] = 3;
    EXPECT_EQ(errors_of(j), (Errors{"network.layers[1].peephole: unknown field", "horizon: unknown field"}));
}

TEST(SpecValidation, UnknownActivation) {
    json j = valid_spec();
    j["network"]["layers"][0]["activation"] = "swish";
    EXPECT_EQ(errors_of(j), Errors{"network.layers[0].activation: unknown activation \"swish\" (expected linear, tanh, sigmoid, relu, elu, softplus or hard_sigmoid)"});
}

TEST(SpecValidation, HardSigmoidNeedsItsNumbers) {
    json j = valid_spec();
    j["network"]["layers"][0]["activation"] = "hard_sigmoid";
    EXPECT_EQ(errors_of(j), Errors{"network.layers[0].activation: hard_sigmoid needs its slope and offset written out: {\"type\": \"hard_sigmoid\", \"slope\": ..., \"offset\": ...}"});
    j["network"]["layers"][0]["activation"] = {{"type", "hard_sigmoid"}, {"slope", 0.2}};
    EXPECT_EQ(errors_of(j), Errors{"network.layers[0].activation.offset: required field is missing"});
}

TEST(SpecValidation, UnknownLayerType) {
    json j = valid_spec();
    j["network"]["layers"][1]["type"] = "gru";
    EXPECT_EQ(errors_of(j), Errors{"network.layers[1].type: unknown layer type \"gru\" (expected dense or lstm)"});
}

TEST(SpecValidation, BadName) {
    json j = valid_spec();
    j["name"] = "2fast";
    EXPECT_EQ(errors_of(j), Errors{"name: \"2fast\" is not a C identifier (letters, digits, underscore; not starting with a digit; at most 31 characters; not a keyword)"});
    j["name"] = "double";
    EXPECT_EQ(errors_of(j).size(), 1u);
    j["name"] = "tiny";
    j["inputs"][0]["name"] = "fuel-ms";
    EXPECT_EQ(errors_of(j), (Errors{"inputs[0].name: \"fuel-ms\" is not a valid name (letters, digits, underscore; not starting with a digit; at most 31 characters)",
                                    "network.inputs[1].signal: \"u\" names no input signal",
                                    "inputs[0]: input \"fuel-ms\" is not used by network.inputs, so it cannot act on the model"}));
}

TEST(SpecValidation, SignalNamesMustDifferInMoreThanCase) {
    json j = valid_spec();
    j["outputs"].push_back({{"name", "U"}, {"unit", "1"}, {"range", {0, 1}}});
    const Errors e = errors_of(j);
    ASSERT_GE(e.size(), 1u);
    EXPECT_EQ(e[0], "outputs[1].name: duplicate signal name \"U\" (names must differ in more than letter case)");
}

TEST(SpecValidation, FloatSpecsNeedAReachableQpTolerance) {
    json j = valid_spec();
    j["precision"] = "float";
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "solver": {"qp": {"tolerance": 1e-9}}})");
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.qp.tolerance: 1e-09 is below what float arithmetic reaches (use >= 1e-6 with precision float)"});
}

namespace {

// The validated solver options of spec j; a test failure (and the defaults) when it is refused.
SolverOptions solver_options_of(const json& j) {
    Diagnostics d;
    const auto spec = load_spec_text(j.dump(), d);
    if (!spec) {
        ADD_FAILURE() << d.text();
        return {};
    }
    return spec->mpc->solver;
}

}  // namespace

TEST(SpecValidation, FloatSpecsDefaultToAQpToleranceOf1e4) {
    json j = valid_spec();
    j["precision"] = "float";
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}]})");
    EXPECT_EQ(solver_options_of(j).qp_tolerance, 1e-4);
    j["precision"] = "double";
    EXPECT_EQ(solver_options_of(j).qp_tolerance, 1e-8);
}

// mu's target is min(qp.tolerance, qp.complementarity_tolerance), the latter 1e-6 unless given, so
// float's 1e-4 residual tolerance does not leave the interior point at mu = 1e-4 (docs/spec.md)
TEST(SpecValidation, ComplementarityToleranceDefaultsTo1e6) {
    json j = valid_spec();
    j["precision"] = "float";
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}]})");
    EXPECT_EQ(solver_options_of(j).qp_complementarity_tolerance, 1e-6);
    j["mpc"]["solver"] = {{"qp", {{"complementarity_tolerance", 1e-7}}}};
    EXPECT_EQ(solver_options_of(j).qp_complementarity_tolerance, 1e-7);
}

TEST(SpecValidation, RtiInputStepLimitIsAFractionOfTheRange) {
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "solver": {"rti_input_step_limit": 1.5}})");
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.rti_input_step_limit: expected 0 (no limit) .. 1 (a fraction of each input's range), got 1.5"});
    j["mpc"]["solver"]["rti_input_step_limit"] = -0.1;
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.rti_input_step_limit: expected 0 (no limit) .. 1 (a fraction of each input's range), got -0.1"});
    j["mpc"]["solver"]["rti_input_step_limit"] = 0;
    EXPECT_EQ(solver_options_of(j).rti_input_step_limit, 0.0);
    j["mpc"]["solver"].erase("rti_input_step_limit");
    EXPECT_EQ(solver_options_of(j).rti_input_step_limit, 0.25);
}

TEST(SpecValidation, RtiPreparationIterationsAreZeroToTen) {
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "solver": {"rti_preparation_iterations": 11}})");
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.rti_preparation_iterations: expected 0 (classic RTI) .. 10, got 11"});
    j["mpc"]["solver"]["rti_preparation_iterations"] = -1;
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.rti_preparation_iterations: expected 0 (classic RTI) .. 10, got -1"});
    j["mpc"]["solver"]["rti_preparation_iterations"] = 1.5;
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.rti_preparation_iterations: expected an integer, got a fractional number"});
    j["mpc"]["solver"]["rti_preparation_iterations"] = 2;
    EXPECT_EQ(solver_options_of(j).rti_preparation_iterations, 2);
    j["mpc"]["solver"].erase("rti_preparation_iterations");
    EXPECT_EQ(solver_options_of(j).rti_preparation_iterations, 0);
}

TEST(SpecValidation, ComplementarityToleranceMustBePositiveAndReachableInFloat) {
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "solver": {"qp": {"complementarity_tolerance": 0}}})");
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.qp.complementarity_tolerance: must be > 0"});
    j["precision"] = "float";
    j["mpc"]["solver"]["qp"]["complementarity_tolerance"] = 1e-9;
    EXPECT_EQ(errors_of(j), Errors{"mpc.solver.qp.complementarity_tolerance: 1e-09 is below what float arithmetic reaches "
                                   "(use >= 1e-8 with precision float)"});
}

namespace {

// A boolean solver option at `path` under mpc.solver: true when absent, false when given so, and the
// exact error for a value of another type.
void expect_boolean_option_defaulting_to_true(const std::vector<std::string>& path, bool SolverOptions::*field,
                                              const json& wrong, const std::string& error) {
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}]})");
    Diagnostics d;
    auto spec = load_spec_text(j.dump(), d);
    ASSERT_TRUE(spec.has_value()) << d.text();
    EXPECT_TRUE(spec->mpc->solver.*field);
    json* at = &j["mpc"]["solver"];
    for (size_t k = 0; k + 1 < path.size(); ++k) at = &(*at)[path[k]];
    (*at)[path.back()] = false;
    spec = load_spec_text(j.dump(), d);
    ASSERT_TRUE(spec.has_value()) << d.text();
    EXPECT_FALSE(spec->mpc->solver.*field);
    (*at)[path.back()] = wrong;
    EXPECT_EQ(errors_of(j), Errors{error});
}

}  // namespace

TEST(SpecValidation, QpWarmStartIsABooleanDefaultingToTrue) {
    expect_boolean_option_defaulting_to_true({"qp", "warm_start"}, &SolverOptions::qp_warm_start, 1,
                                             "mpc.solver.qp.warm_start: expected true or false, got a number");
}

TEST(SpecValidation, JacobianCacheIsABooleanDefaultingToTrue) {
    expect_boolean_option_defaulting_to_true({"jacobian_cache"}, &SolverOptions::jacobian_cache, "yes",
                                             "mpc.solver.jacobian_cache: expected true or false, got a string");
}

TEST(SpecValidation, ActiveSetNeedsAQuadraticPenaltyOnEverySoftSide) {
    // the active-set QP method makes a soft side's slack an unknown with the cost 1/2 Z s^2 + z s: a
    // side with Z = 0 is rejected, naming the field; the interior-point methods accept it
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "outputs": [{"signal": "y", "lower": 0, "upper": 4, "soft": true, "zl": 1, "zu": 1, "Zu": 10}],
                               "solver": {"qp": {"method": "active_set"}}})");
    EXPECT_EQ(errors_of(j), Errors{"mpc.outputs[0].Zl: must be > 0 with mpc.solver.qp.method = active_set (a soft lower bound's slack needs a quadratic penalty), got 0"});
    Diagnostics d;
    j["mpc"]["outputs"][0]["Zl"] = 5;
    EXPECT_TRUE(load_spec_text(j.dump(), d).has_value()) << d.text();
    j["mpc"]["outputs"][0].erase("Zl");
    j["mpc"]["solver"]["qp"]["method"] = "condensed";
    EXPECT_TRUE(load_spec_text(j.dump(), d).has_value()) << d.text();
}

TEST(SpecValidation, LowerAboveUpper) {
    json j = valid_spec();
    j["outputs"][0]["range"] = {5, 0};
    EXPECT_EQ(errors_of(j), Errors{"outputs[0].range: lower 5 > upper 0"});
}

TEST(SpecValidation, EmptyLayer) {
    json j = valid_spec();
    j["network"]["layers"][1]["units"] = 0;
    j["network"]["layers"][1]["input_weights"] = {{"shape", {0, 3}}, {"data", json::array()}};
    j["network"]["layers"][1]["recurrent_weights"] = {{"shape", {0, 0}}, {"data", json::array()}};
    j["network"]["layers"][1]["bias"] = json::array();
    const Errors e = errors_of(j);
    ASSERT_GE(e.size(), 1u);
    EXPECT_EQ(e[0], "network.layers[1].units: empty layer: units must be >= 1, got 0");
    json k = valid_spec();
    k["network"]["layers"][0]["weights"] = {{"shape", {0, 2}}, {"data", json::array()}};
    k["network"]["layers"][0]["bias"] = json::array();
    EXPECT_EQ(errors_of(k)[0], "network.layers[0].weights: empty layer (0 rows)");
}

TEST(SpecValidation, InputThatNamesNoSignal) {
    json j = valid_spec();
    j["network"]["inputs"][0]["signal"] = "imep";
    EXPECT_EQ(errors_of(j), Errors{"network.inputs[0].signal: \"imep\" names no output signal"});
    j["network"]["inputs"][0] = {{"source", "measured"}, {"signal", "y"}};
    EXPECT_EQ(errors_of(j), Errors{"network.inputs[0].source: expected \"input\" (manipulated input at cycle k) or \"output\" (output fed back from cycle k-1), got \"measured\""});
}

TEST(SpecValidation, ScalingLengthsAndSigns) {
    json j = valid_spec();
    j["network"]["input_scaling"]["scale"] = {1.0, 0.0};
    j["network"]["output_scaling"]["offset"] = {1.0, 2.0};
    EXPECT_EQ(errors_of(j), (Errors{"network.input_scaling.scale[1]: scale must be > 0, got 0",
                                    "network.output_scaling.offset: expected 1 entries, got 2"}));
}

TEST(SpecValidation, GateOrderMustBeAPermutation) {
    json j = valid_spec();
    j["network"]["layers"][1]["gate_order"] = {"input", "forget", "forget", "output"};
    EXPECT_EQ(errors_of(j), Errors{"network.layers[1].gate_order: expected a permutation of [\"input\", \"forget\", \"cell\", \"output\"]"});
}

TEST(SpecValidation, LastLayerMustMatchTheOutputs) {
    json j = valid_spec();
    j["network"]["layers"][2]["weights"] = {{"shape", {2, 2}}, {"data", {{1.0, 0.0}, {0.0, 1.0}}}};
    j["network"]["layers"][2]["bias"] = {0.0, 0.0};
    EXPECT_EQ(errors_of(j), Errors{"network.layers[2]: last layer has 2 outputs, the spec has 1 output signals"});
}

TEST(SpecValidation, NeedsAnLstm) {
    json j = valid_spec();
    j["network"]["layers"].erase(1);
    j["network"]["layers"][1]["weights"] = {{"shape", {1, 3}}, {"data", {{1.0, 0.0, 1.0}}}};
    EXPECT_EQ(errors_of(j), Errors{"network.layers: at least one lstm layer is required (the model state is the LSTM cell and hidden states)"});
}

TEST(SpecValidation, WrongTypes) {
    json j = valid_spec();
    j["version"] = "1";
    j["precision"] = "half";
    j["inputs"][0]["range"] = {0};
    EXPECT_EQ(errors_of(j), (Errors{"version: expected an integer, got a string", "precision: expected \"double\" or \"float\", got \"half\"",
                                    "inputs[0].range: expected [min, max], got 1 numbers"}));
}

TEST(SpecValidation, MissingFields) {
    json j = valid_spec();
    j.erase("format");
    j["network"].erase("output_scaling");
    EXPECT_EQ(errors_of(j), (Errors{"format: required field is missing", "network.output_scaling: required field is missing"}));
}

TEST(SpecValidation, AllErrorsAreReportedNotOnlyTheFirst) {
    json j = valid_spec();
    j["name"] = "a b";
    j["outputs"][0]["range"] = {5, 0};
    j["network"]["layers"][2]["weights"] = {{"shape", {1, 3}}, {"data", {{1.0, 2.0, 3.0}}}};
    j["network"]["input_scaling"]["scale"] = {1.0, -1.0};
    EXPECT_EQ(errors_of(j).size(), 4u);
}

TEST(SpecValidation, TestVectorsMustBeReproduced) {
    json j = valid_spec();
    j["test_vectors"] = {{{"name", "wrong"}, {"inputs", {{2.0, 0.5}, {2.0, 0.6}}}, {"outputs", {{9.0}, {9.0}}}, {"tolerance", 1e-9}}};
    const Errors e = errors_of(j);
    ASSERT_EQ(e.size(), 1u);
    EXPECT_EQ(e[0].rfind("test_vectors[0].outputs: the weights do not reproduce these outputs: deviation ", 0), 0u) << e[0];
}

TEST(SpecValidation, TestVectorShapes) {
    json j = valid_spec();
    j["test_vectors"] = {{{"inputs", {{2.0, 0.5, 1.0}}}, {"outputs", {{1.0}, {2.0}}}, {"initial_state", {0.0}}}};
    EXPECT_EQ(errors_of(j), (Errors{"test_vectors[0].outputs: expected 1 rows (one per input row), got 2",
                                    "test_vectors[0].inputs[0]: expected 2 entries, got 3",
                                    "test_vectors[0].initial_state: expected 4 entries, got 1"}));
}

TEST(SpecValidation, MpcPartIsReadAndValidatedToo) {
    // Field-level problems (types, names of options) are reported first; relations between fields are
    // checked once every field could be read, so that one typo does not cause a cascade of messages.
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 3, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "solver": {"mode": "fast", "qp": {"method": "dense"}}})");
    EXPECT_EQ(errors_of(j), (Errors{"mpc.solver.mode: expected \"sqp\" or \"rti\", got \"fast\"",
                                    "mpc.solver.qp.method: expected \"auto\", \"riccati\", \"condensed\" or \"active_set\", got \"dense\""}));
    j["mpc"] = json::parse(R"({"horizon": 0, "outputs": [{"signal": "z", "weight": -1}],
                               "inputs": [{"signal": "u", "lower": 1, "upper": 0}]})");
    EXPECT_EQ(errors_of(j), (Errors{"mpc.horizon: expected an integer in 1..1000, got 0",
                                    "mpc.outputs[0].signal: \"z\" names no output signal",
                                    "mpc.outputs[0].weight: must be >= 0, got -1",
                                    "mpc.inputs[0]: lower 1 > upper 0"}));
}

namespace {

// The base spec as compact JSON text with `from` replaced by `to` (once; the test fails when absent).
std::string valid_text_with(const std::string& from, const std::string& to) {
    std::string text = valid_spec().dump();
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    return text;
}

}  // namespace

TEST(SpecValidation, DuplicateKeysAreRefusedWithTheirPath) {
    // JSON parsers keep the last of two equal keys silently; a spec naming a field twice is ambiguous
    std::string text = valid_text_with("\"units\":2", "\"units\":2,\"units\":3");
    text.replace(0, 1, "{\"name\":\"other\",");
    EXPECT_EQ(errors_of_text(text), (Errors{"name: duplicate key (the object already has a field of this name)",
                                            "network.layers[1].units: duplicate key (the object already has a field of this name)"}));
    // equal keys in different objects are not duplicates
    Diagnostics d;
    EXPECT_TRUE(load_spec_text(valid_spec().dump(), d).has_value()) << d.text();
}

TEST(SpecValidation, IntegersBeyond64BitsAreOutOfRangeNotFractional) {
    // 2^64 + 2 does not fit the JSON library's integers and arrives as a double; 2^64 - 1 fits its
    // unsigned integers and must not wrap to -1
    EXPECT_EQ(errors_of_text(valid_text_with("\"units\":2", "\"units\":18446744073709551618")),
              Errors{"network.layers[1].units: integer out of range: 1.8446744073709552e+19 (at most 1000000000 in magnitude)"});
    EXPECT_EQ(errors_of_text(valid_text_with("\"units\":2", "\"units\":18446744073709551615")),
              Errors{"network.layers[1].units: integer out of range: 18446744073709551615 (at most 1000000000 in magnitude)"});
    EXPECT_EQ(errors_of_text(valid_text_with("\"version\":1", "\"version\":-1000000001")),
              Errors{"version: integer out of range: -1000000001 (at most 1000000000 in magnitude)"});
    EXPECT_EQ(errors_of_text(valid_text_with("\"version\":1", "\"version\":1.5")),
              Errors{"version: expected an integer, got a fractional number"});
}

TEST(SpecValidation, TheFirst100ProblemsAreKeptAndAllCounted) {
    // a hostile file can hold millions of bad values: their messages are counted, the first 100 kept
    json j = valid_spec();
    j["network"]["layers"][0]["bias"] = json::array();
    for (int i = 0; i < 1000; ++i) j["network"]["layers"][0]["bias"].push_back("x");
    Diagnostics d;
    EXPECT_FALSE(load_spec_text(j.dump(), d).has_value());
    EXPECT_EQ(d.count(), 1000u);
    ASSERT_EQ(d.items().size(), 100u);
    EXPECT_EQ(d.items()[99].text(), "network.layers[0].bias[99]: expected a number, got a string");
    EXPECT_EQ(d.text().substr(d.text().size() - 15), "(and 900 more)\n");
}

namespace {

json with_mpc(json j) {
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "outputs": [{"signal": "y", "weight": 1, "reference": 2}]})");
    return j;
}

}  // namespace

TEST(SpecValidation, NumbersOutsideThePrecisionAreRefused) {
    // every number the generated code holds must be a constant of its precision: a float weight above
    // 3.4e38 or a float bound of 1e39 was printed as "inf.0f", C that does not compile
    json j = with_mpc(valid_spec());
    j["precision"] = "float";
    j["network"]["layers"][0]["weights"]["data"][1][0] = 3.5e38;
    j["network"]["layers"][1]["bias"][3] = -1e39;
    j["network"]["output_scaling"]["offset"][0] = 1e300;
    j["mpc"]["outputs"][0]["upper"] = 1e39;
    j["mpc"]["inputs"][0]["rate_weight"] = 4e38;
    EXPECT_EQ(errors_of(j), (Errors{"network.output_scaling.offset[0]: 1e+300 is outside the range of float (largest 3.40282e+38)",
                                    "network.layers[0].weights.data[1][0]: 3.5e+38 is outside the range of float (largest 3.40282e+38)",
                                    "network.layers[1].bias[3]: -1e+39 is outside the range of float (largest 3.40282e+38)",
                                    "mpc.outputs[0].upper: 1e+39 is outside the range of float (largest 3.40282e+38); leave the bound out for none",
                                    "mpc.inputs[0].rate_weight: 4e+38 is outside the range of float (largest 3.40282e+38)"}));
    // the same numbers are doubles, and an absent bound is no number at all
    j["precision"] = "double";
    j["mpc"]["outputs"][0].erase("upper");
    Diagnostics d;
    load_spec_text(j.dump(), d);
    for (const auto& e : d.items()) EXPECT_EQ(e.text().find("outside the range"), std::string::npos) << e.text();
}

TEST(SpecValidation, ScalesAndTheirInversesMustBeNormalNumbers) {
    // a float scale of 2e-39 is subnormal and its inverse overflows; a double scale of 1e-310 likewise
    json j = valid_spec();
    j["precision"] = "float";
    j["network"]["input_scaling"]["scale"][1] = 2e-39;
    j["network"]["output_scaling"]["scale"][0] = 1e38;
    EXPECT_EQ(errors_of(j), (Errors{"network.input_scaling.scale[1]: 2e-39 is outside 1.17549e-38 .. 8.50706e+37, where a scale and its inverse are both normal float numbers",
                                    "network.output_scaling.scale[0]: 1e+38 is outside 1.17549e-38 .. 8.50706e+37, where a scale and its inverse are both normal float numbers"}));
    j["precision"] = "double";
    j["network"]["input_scaling"]["scale"][1] = 1e-310;
    j["network"]["output_scaling"]["scale"][0] = 1.0;
    EXPECT_EQ(errors_of(j), Errors{"network.input_scaling.scale[1]: 1e-310 is outside 2.22507e-308 .. 4.49423e+307, where a scale and its inverse are both normal double numbers"});
}

TEST(SpecValidation, TolerancesMustStayPositiveInThePrecision) {
    // 1e-40 becomes 0 (or a subnormal) in float: a tolerance of 0 is never met
    json j = with_mpc(valid_spec());
    j["precision"] = "float";
    j["mpc"]["solver"] = {{"tol_stationarity", 1e-40}, {"tol_constraint", 1e39}};
    EXPECT_EQ(errors_of(j), (Errors{"mpc.solver.tol_stationarity: 1e-40 is below the smallest normal float (1.17549e-38)",
                                    "mpc.solver.tol_constraint: 1e+39 is outside the range of float (largest 3.40282e+38)"}));
}

TEST(SpecValidation, UnitsCannotEndOrOpenACommentOfTheGeneratedCode) {
    // a unit is copied into comments of <name>_model.h and <name>_solver.h; this one closed the comment
    // and put a definition into the header
    const std::string rule = "; a unit is copied into comments of the generated code, so it must be printable ASCII without \"/*\", \"*/\", \"\\\" or \"??\"";
    json j = valid_spec();
    j["inputs"][0]["unit"] = "ms */ int injected = 1; /*";
    j["outputs"][0]["unit"] = "bar\n#define X";
    EXPECT_EQ(errors_of(j), (Errors{"inputs[0].unit: contains \"*/\"" + rule, "outputs[0].unit: contains a line break" + rule}));
    const std::vector<std::pair<std::string, std::string>> refused = {
        {"/* x", "\"/*\""}, {"ms\\", "\"\\\""}, {"ms ?" "?/", "\"??\""}, {"\xc2\xb0" "C", "a character outside printable ASCII"}, {"a\tb", "a character outside printable ASCII"}};
    for (const auto& [unit, why] : refused) {
        j["outputs"][0]["unit"] = unit;
        j["inputs"][0]["unit"] = "ms";
        EXPECT_EQ(errors_of(j), Errors{"outputs[0].unit: contains " + why + rule}) << unit;
    }
    j["outputs"][0]["unit"] = std::string(65, 'm');
    EXPECT_EQ(errors_of(j), Errors{"outputs[0].unit: at most 64 characters, got 65"});
    j["outputs"][0]["unit"] = "bar/CAD (x*y) [-] 100% a/b";
    Diagnostics d;
    EXPECT_TRUE(load_spec_text(j.dump(), d).has_value()) << d.text();
}

TEST(SpecValidation, TheDescriptionIsNotCopiedIntoTheGeneratedFiles) {
    // the description may hold any text because no generated file contains it (nor a test vector's name)
    json j = with_mpc(valid_spec());
    j["description"] = "DESCRIPTION_MARK */ int injected = 1; /*";
    Diagnostics d;
    auto plain = load_spec_text(j.dump(), d);
    ASSERT_TRUE(plain.has_value()) << d.text();
    for (const auto& [name, text] : generate_files(*plain)) {
        EXPECT_EQ(text.find("DESCRIPTION_MARK"), std::string::npos) << name;
        EXPECT_EQ(text.find("injected"), std::string::npos) << name;
    }
}

TEST(SpecValidation, SizesAreBoundedSoThatNoProductOverflows) {
    // units = 10^9 made 4 * units overflow ("expected -294967296x3"); every size has a bound, and the
    // layers after an oversized one are not compared with it
    json j = valid_spec();
    j["network"]["layers"][1]["units"] = 1000000000;
    EXPECT_EQ(errors_of(j), Errors{"network.layers[1].units: expected at most 1024, got 1000000000"});
    json k = valid_spec();
    k["network"]["layers"][0]["weights"] = {{"shape", {4097, 0}}, {"data", json::array()}};
    for (int r = 0; r < 4097; ++r) k["network"]["layers"][0]["weights"]["data"].push_back({0.0, 0.0});
    k["network"]["layers"][0]["weights"]["shape"] = {4097, 2};
    EXPECT_EQ(errors_of(k)[0], "network.layers[0].weights: at most 4096 rows (outputs of a dense layer), got 4097");
    json m = valid_spec();
    for (int i = 0; i < 64; ++i) m["outputs"].push_back({{"name", "z" + std::to_string(i)}, {"unit", "1"}, {"range", {0, 1}}});
    EXPECT_EQ(errors_of(m)[0], "outputs: at most 64 signals, got 65");
    json layers = valid_spec();
    for (int i = 0; i < 62; ++i) layers["network"]["layers"].push_back(layers["network"]["layers"][2]);
    EXPECT_EQ(errors_of(layers)[0], "network.layers: at most 64 layers, got 65");
}

TEST(SpecValidation, TheGeneratedQpArraysAreBounded) {
    // horizon x (states z)^2, and for the condensed and active-set methods (N NU + 2 N NG)^2, stay
    // below 2^24 elements; the tiny spec has at most 4 + 1 + 1 = 6 states z and 3 rows per stage
    json j = with_mpc(valid_spec());
    j["mpc"]["horizon"] = 1000;
    j["mpc"]["outputs"][0].erase("reference");
    Diagnostics d;
    EXPECT_TRUE(load_spec_text(j.dump(), d).has_value()) << d.text();  // Riccati: 1001 x 6 x 6
    j["mpc"]["solver"] = {{"qp", {{"method", "active_set"}, {"max_iterations", 100}}}};
    EXPECT_EQ(errors_of(j), Errors{"mpc.horizon: the generated QP would need arrays of up to 49000000 elements (horizon 1000, 6 states z at most), "
                                   "more than 16777216; shorten the horizon or choose a smaller network"});
}

TEST(SpecValidation, ReservedIdentifiersAreRefused) {
    // C reserves an underscore and a capital letter first (the macros <NAME>_...), C++ "__" anywhere
    json j = valid_spec();
    j["name"] = "_Mini";
    EXPECT_EQ(errors_of(j), Errors{"name: \"_Mini\" would make reserved identifiers in the generated code (_MINI_NX): "
                                   "the name must not start or end with an underscore or contain \"__\""});
    j["name"] = "mini_";
    EXPECT_EQ(errors_of(j), Errors{"name: \"mini_\" would make reserved identifiers in the generated code (mini__model_step): "
                                   "the name must not start or end with an underscore or contain \"__\""});
    j["name"] = "mi__ni";
    EXPECT_EQ(errors_of(j).size(), 1u);
    j["name"] = "true";
    EXPECT_EQ(errors_of(j), Errors{"name: \"true\" is not a C identifier (letters, digits, underscore; not starting with a digit; at most 31 characters; not a keyword)"});
    j["name"] = "tiny";
    j["inputs"][0]["name"] = "_u";
    j["network"]["inputs"][1]["signal"] = "_u";
    EXPECT_EQ(errors_of(j), Errors{"inputs[0].name: \"_u\" would make reserved identifiers in the generated code (TINY_U__U): "
                                   "a signal name must not start with an underscore or contain \"__\""});
}

TEST(SpecValidation, DisturbanceGainsNameTheirField) {
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "disturbance": {"outputs": [{"signal": "y", "gain": 0.2}]}})");
    Diagnostics d;
    auto spec = load_spec_text(j.dump(), d);
    ASSERT_TRUE(spec.has_value()) << d.text();
    ASSERT_EQ(spec->mpc->disturbance.size(), 1u);
    EXPECT_EQ(spec->mpc->disturbance[0].index, 0);
    EXPECT_EQ(spec->mpc->disturbance[0].gain, 0.2);
    j["mpc"]["disturbance"]["outputs"][0]["gain"] = 0;
    EXPECT_EQ(errors_of(j), Errors{"mpc.disturbance.outputs[0].gain: expected a filter gain in (0, 1] (1: the last cycle's prediction error alone), got 0"});
    j["mpc"]["disturbance"]["outputs"][0]["gain"] = 1.5;
    EXPECT_EQ(errors_of(j), Errors{"mpc.disturbance.outputs[0].gain: expected a filter gain in (0, 1] (1: the last cycle's prediction error alone), got 1.5"});
    j["mpc"]["disturbance"]["outputs"] = json::parse(R"([{"signal": "y", "gain": 0.2}, {"signal": "y", "gain": 0.3}])");
    EXPECT_EQ(errors_of(j), Errors{"mpc.disturbance.outputs[1].signal: output \"y\" is listed twice"});
    j["mpc"]["disturbance"]["outputs"] = json::parse(R"([{"signal": "z", "gain": 0.2}])");
    EXPECT_EQ(errors_of(j), Errors{"mpc.disturbance.outputs[0].signal: \"z\" names no output signal"});
    j["mpc"]["disturbance"]["outputs"] = json::array();
    EXPECT_EQ(errors_of(j), Errors{"mpc.disturbance.outputs: expected at least one output (leave mpc.disturbance out for none)"});
    j["mpc"]["disturbance"] = json::parse(R"({"outputs": [{"signal": "y"}]})");
    const Errors e = errors_of(j);
    ASSERT_EQ(e.size(), 1u);
    EXPECT_NE(e[0].find("mpc.disturbance.outputs[0].gain"), std::string::npos) << e[0];
}

// A soft bound that the model's outputs at the spec's own test vectors violate at a quarter of the steps
// or more gets a warning naming the bound; the spec stays valid.
TEST(SpecValidation, WarnsForASoftBoundActiveAtTheTestVectors) {
    json j = valid_spec();
    j["mpc"] = json::parse(R"({"horizon": 2, "inputs": [{"signal": "u", "lower": 0, "upper": 1}],
                               "outputs": [{"signal": "y", "weight": 1, "lower": 0, "upper": 5, "soft": true,
                                            "zl": 1, "zu": 1, "Zl": 1, "Zu": 1}]})");
    // the network's outputs for a short input sequence, taken from the reference model
    Diagnostics d0;
    auto base = load_spec_text(j.dump(), d0);
    ASSERT_TRUE(base.has_value()) << d0.text();
    EXPECT_TRUE(d0.warnings().empty());
    const std::vector<std::vector<double>> v = {{2.5, 0.2}, {2.5, 0.4}, {2.5, 0.6}, {2.5, 0.8}};
    Eigen::MatrixXd vm(4, 2);
    for (int k = 0; k < 4; ++k) vm(k, 0) = v[k][0], vm(k, 1) = v[k][1];
    const ReferenceModel ref(*base);
    const Eigen::MatrixXd ym = ref.simulate(Eigen::VectorXd::Zero(ref.nx()), vm);
    std::vector<std::vector<double>> y;
    double lo = ym(0, 0);
    for (int k = 0; k < 4; ++k) {
        y.push_back({ym(k, 0)});
        lo = std::min(lo, ym(k, 0));
    }
    j["test_vectors"] = json::array({{{"name", "t"}, {"inputs", v}, {"outputs", y}, {"tolerance", 1e-9}}});
    // a lower bound above every output: active at 4 of 4 steps
    j["mpc"]["outputs"][0]["lower"] = lo + 10;
    j["mpc"]["outputs"][0]["upper"] = lo + 20;
    Diagnostics d;
    ASSERT_TRUE(load_spec_text(j.dump(), d).has_value()) << d.text();
    ASSERT_EQ(d.warnings().size(), 1u);
    EXPECT_EQ(d.warnings()[0].path, "mpc.outputs[0].lower");
    EXPECT_NE(d.warnings()[0].message.find("active at 4 of the 4 test-vector steps"), std::string::npos) << d.warnings()[0].message;
    // bounds around every output: no warning
    j["mpc"]["outputs"][0]["lower"] = lo - 10;
    Diagnostics d2;
    ASSERT_TRUE(load_spec_text(j.dump(), d2).has_value()) << d2.text();
    EXPECT_TRUE(d2.warnings().empty());
}
