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

// Renders model.c/model.h.mustache (the layer kernels as partials) from facts of the IR: sizes, tables,
// flags and buffer names; all C text is in the templates.
void emit_model(const ModelIR& ir, const EmitInfo& info, FileSet& out);

// Renders templates/<template_file> without HTML escaping (the output is C, not HTML);
// throws std::runtime_error when the template does not parse.
std::string render_template(const std::string& template_file, const kainjow::mustache::data& data);

// The same with the lines of standalone section tags dropped (as the mustache spec has them), so that a
// false flag leaves no blank line.
std::string render_template_standalone(const std::string& template_file, const kainjow::mustache::data& data);

// Fields every template uses: name, NAME, generator_version, spec_hash, real.
kainjow::mustache::data common_data(const ModelIR& ir, const EmitInfo& info);

}  // namespace nmpcgen
