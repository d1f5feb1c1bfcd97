// Writing the generated files into the output folder.
#pragma once

#include <string>

#include "diagnostics.hpp"
#include "emit_model.hpp"

namespace nmpcgen {

// Writes the files into out_dir: all of them or none (they go to a temporary folder beside out_dir
// first, which then replaces out_dir). Existing files in out_dir that nmpcgen did not write are an error.
bool write_files(const FileSet& files, const std::string& out_dir, Diagnostics& diag);

}  // namespace nmpcgen
