// The whole pipeline, parse -> validate -> model IR -> emit, as the CLI and the tests call it.
#pragma once

#include <optional>
#include <string>

#include "diagnostics.hpp"
#include "emit_model.hpp"
#include "emit_solver.hpp"
#include "spec.hpp"

namespace nmpcgen {

extern const char* const kGeneratorVersion;

// Parse and validate a spec file, and check its embedded test vectors against the reference model.
std::optional<Spec> load_spec(const std::string& path, Diagnostics& diag);
std::optional<Spec> load_spec_text(const std::string& json_text, Diagnostics& diag);

// Every file of the generated folder, in memory; with bindings (only for a spec with an mpc section).
FileSet generate_files(const Spec& validated_spec, const BindingOptions& bindings = {});

}  // namespace nmpcgen
