// Stage 1 of the pipeline: JSON text -> Spec.
// Checks syntax (with line and column), duplicate keys, field names, JSON types, finiteness and the shape of every
// matrix against its own "shape" field. Relations between fields are spec_validate's job.
#pragma once

#include <cstddef>
#include <optional>
#include <string>

#include "diagnostics.hpp"
#include "spec.hpp"

namespace nmpcgen {

// Returns a Spec when the text is JSON and every field could be read; otherwise records every problem
// found (not only the first) and returns nullopt.
std::optional<Spec> parse_spec(const std::string& json_text, Diagnostics& diag);

// The largest spec file read unless the caller allows more (nmpcgen --max-spec-size).
constexpr size_t kDefaultSpecSizeLimit = size_t{64} << 20;

// The text of a spec file of at most max_bytes; a missing, unreadable or larger file, or a directory,
// is a diagnostic.
std::optional<std::string> read_spec_file(const std::string& path, size_t max_bytes, Diagnostics& diag);

// Reads a file (at most kDefaultSpecSizeLimit bytes) and parses it; an unreadable file is a diagnostic too.
std::optional<Spec> parse_spec_file(const std::string& path, Diagnostics& diag);

}  // namespace nmpcgen
