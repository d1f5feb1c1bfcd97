// The whole pipeline, parse -> validate -> model IR -> emit, as the CLI and the tests call it.
#pragma once

#include <optional>
#include <string>

#include "diagnostics.hpp"
#include "emit_model.hpp"
#include "spec.hpp"

namespace nmpcgen {

extern const char* const kGeneratorVersion;

// Parse and validate a spec file, and check its embedded test vectors against the reference model.
std::optional<Spec> load_spec(const std::string& path, Diagnostics& diag);
std::optional<Spec> load_spec_text(const std::string& json_text, Diagnostics& diag);

// Every file of the generated folder, in memory.
FileSet generate_files(const Spec& validated_spec);

// Writes the files into out_dir: all of them or none (they go to a temporary folder beside out_dir
// first, which then replaces out_dir). Existing files in out_dir that nmpcgen did not write are an error.
bool write_files(const FileSet& files, const std::string& out_dir, Diagnostics& diag);

}  // namespace nmpcgen
