// `nmpcgen verify`: compiles the generated sources with the system C compiler, drives them through a
// small text protocol (templates/verify_driver.c.mustache) and compares every answer with the reference
// model and reference solver on many scenarios. Prints a table of deviations; PASS or FAIL.
#pragma once

#include <string>

namespace nmpcgen {

struct VerifyOptions {
    std::string spec_path;
    std::string generated_dir;  // empty: generate into a temporary folder
    std::string c_compiler = "cc";
    unsigned seed = 1;
    int scenarios = 20;
    int closed_loop_cycles = 120;
    bool verbose = false;
    // > 0: only the converged-OCP check (verify.cpp, run_ocp_check) on this many states per QP method
    int ocp_states = 0;
};

// Returns the process exit code: 0 PASS, 1 FAIL or a spec error, 2 when the driver cannot be built.
int run_verify(const VerifyOptions& options);

}  // namespace nmpcgen
