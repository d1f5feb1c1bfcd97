// Stage 2 of the pipeline: relations between fields of a parsed Spec (sizes that must chain, names
// that must resolve, ranges that must be ordered). Resolves signal names to indices on the way.
#pragma once

#include "diagnostics.hpp"
#include "spec.hpp"

namespace nmpcgen {

// Records every problem found; returns true when there were none. Fills the `index` fields.
bool validate_spec(Spec& spec, Diagnostics& diag);

// True for names usable as a C identifier prefix (not a keyword, at most 31 characters).
bool is_c_identifier(const std::string& s);

}  // namespace nmpcgen
