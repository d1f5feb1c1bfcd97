// Stage 4 of the pipeline (MPC part): OcpIR -> <name>_qp.h/.c and <name>_solver.h/.c. The algorithms are
// the hand-written templates; this file only supplies sizes, tables and defaults.
#pragma once

#include "emit_model.hpp"
#include "ocp_ir.hpp"

namespace nmpcgen {

void emit_solver(const ModelIR& model, const OcpIR& ocp, const EmitInfo& info, FileSet& out);

}  // namespace nmpcgen
