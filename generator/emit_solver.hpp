// Stage 4 of the pipeline (MPC part): OcpIR -> the configuration header, the instantiations of the
// algorithm sources (solver/) with the spec's tables, the public wrappers and the example; the
// algorithm sources themselves are copied verbatim.
#pragma once

#include <string>
#include <vector>

#include "emit_model.hpp"
#include "ocp_ir.hpp"

namespace nmpcgen {

void emit_solver(const ModelIR& model, const OcpIR& ocp, const EmitInfo& info, FileSet& out);

// The files of a generated folder a build compiles (the algorithm sources are included by them).
std::vector<std::string> compiled_sources(const std::string& name, bool has_solver);

}  // namespace nmpcgen
