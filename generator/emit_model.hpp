// Stage 4 of the pipeline (model part): ModelIR -> <name>_model.h / <name>_model.c.
#pragma once

#include <map>
#include <string>

#include <kainjow/mustache.hpp>

#include "model_ir.hpp"

namespace nmpcgen {

using FileSet = std::map<std::string, std::string>;  // file name -> contents

struct EmitInfo {
    std::string generator_version;
    std::string spec_hash;  // 16 hex digits, FNV-1a of the canonical spec
};

// Renders the mustache templates; numeric tables and the per-layer kernels come from the IR.
void emit_model(const ModelIR& ir, const EmitInfo& info, FileSet& out);

// Renders templates/<template_file> without HTML escaping (the output is C, not HTML);
// throws std::runtime_error when the template does not parse.
std::string render_template(const std::string& template_file, const kainjow::mustache::data& data);

// Fields every template uses: name, NAME, generator_version, spec_hash, real.
kainjow::mustache::data common_data(const ModelIR& ir, const EmitInfo& info);

}  // namespace nmpcgen
