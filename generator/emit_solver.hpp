// Stage 4 of the pipeline (MPC part): OcpIR -> the configuration header, the instantiations of the
// algorithm sources (solver/) with the spec's tables, the public wrappers and the example; the
// algorithm sources themselves are copied verbatim.
#pragma once

#include <string>
#include <vector>

#include "emit_model.hpp"
#include "ocp_ir.hpp"

namespace nmpcgen {

// (the bindings only add the README's sections for them)
struct BindingOptions;
void emit_solver(const ModelIR& model, const OcpIR& ocp, const EmitInfo& info, const BindingOptions& bindings, FileSet& out);

// The bindings of the solver (generate --python / --mex): <name>_python.cpp, <name>_mex.c and the
// spec-independent sources of bindings/ they include.
struct BindingOptions {
    bool python = false;
    bool mex = false;
};
void emit_bindings(const ModelIR& model, const OcpIR& ocp, const EmitInfo& info, const BindingOptions& opt, FileSet& out);

// The files of a generated folder a build compiles (the algorithm sources are included by them).
std::vector<std::string> compiled_sources(const std::string& name, bool has_solver);

}  // namespace nmpcgen
