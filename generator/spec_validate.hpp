// Stage 2 of the pipeline: relations between fields of a parsed Spec (sizes that must chain, names
// that must resolve, ranges that must be ordered). Resolves signal names to indices on the way.
#pragma once

#include <cstddef>

#include "diagnostics.hpp"
#include "spec.hpp"

namespace nmpcgen {

// Bounds on every size, so that no product of sizes in the generator or the generated code overflows
// and the generated arrays stay within kMaxArrayElements (docs/spec.md, "Limits").
constexpr size_t kMaxSignals = 64;          // inputs, and outputs, each
constexpr size_t kMaxNetworkInputs = 256;
constexpr size_t kMaxLayers = 64;
constexpr int kMaxDenseWidth = 4096;        // outputs of a dense layer
constexpr int kMaxLstmUnits = 1024;
constexpr int kMaxStates = 4096;            // 2 per LSTM unit, over all LSTM layers
constexpr int kMaxHorizon = 1000;
constexpr size_t kMaxTestVectors = 1000;
constexpr size_t kMaxTestSteps = 100000;    // per test vector
constexpr long long kMaxArrayElements = 1LL << 24;  // of one generated QP array

// Records every problem found; returns true when there were none. Fills the `index` fields.
bool validate_spec(Spec& spec, Diagnostics& diag);

// True for names usable as a C identifier prefix (not a keyword, at most 31 characters).
bool is_c_identifier(const std::string& s);

}  // namespace nmpcgen
