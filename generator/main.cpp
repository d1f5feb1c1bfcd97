// nmpcgen command line: `generate` and `check` (and `verify`, see verify.cpp).
#include <cstdio>
#include <iostream>
#include <new>

#include <CLI/CLI.hpp>

#include "output_folder.hpp"
#include "pipeline.hpp"
#include "spec_parse.hpp"
#include "verify.hpp"

using namespace nmpcgen;

namespace {

void print_errors(const std::string& spec_path, const Diagnostics& d) {
    for (const auto& e : d.items()) std::cerr << spec_path << ": error: " << e.text() << "\n";
    if (d.count() > d.items().size()) std::cerr << spec_path << ": (" << d.count() - d.items().size() << " more errors not shown)\n";
    std::cerr << spec_path << ": " << d.count() << (d.count() == 1 ? " error" : " errors") << ", nothing written\n";
}

}  // namespace

int run(int argc, char** argv) {
    CLI::App app{
        "nmpcgen: generates a self-contained C99 nonlinear MPC solver for a recurrent network (dense and LSTM "
        "layers) from one JSON spec.\n\n"
        "Typical use:\n"
        "  nmpcgen check specs/hcci.json                 # report every problem in a spec\n"
        "  nmpcgen generate specs/hcci.json -o gen/hcci  # write C sources and a CMakeLists.txt\n\n"
        "The spec format is documented in docs/spec.md."};
    app.require_subcommand(1);
    app.set_version_flag("--version", std::string("nmpcgen ") + kGeneratorVersion);

    std::string spec_path, out_dir;
    bool quiet = false;
    auto* gen = app.add_subcommand("generate", "Validate SPEC and write the generated C sources into DIR.\n"
                                               "Nothing is written when the spec has any error.");
    gen->add_option("spec", spec_path, "spec file (JSON, format version 1)")->required();
    gen->add_option("-o,--output", out_dir, "output folder (created or replaced; must hold only nmpcgen output)")->required();
    gen->add_flag("-q,--quiet", quiet, "print nothing on success");
    BindingOptions bindings;
    gen->add_flag("--python", bindings.python,
                  "also write the Python module <name>_nmpc (pybind11; the folder's CMakeLists.txt builds it)");
    gen->add_flag("--mex", bindings.mex, "also write the MEX function <name>_nmpc for Octave and MATLAB (<name>_mex.c)");

    auto* check = app.add_subcommand("check", "Validate SPEC (fields, shapes, names, embedded test vectors) and "
                                              "print every error; writes nothing.");
    check->add_option("spec", spec_path, "spec file")->required();
    size_t max_spec_mib = kDefaultSpecSizeLimit >> 20;
    for (CLI::App* cmd : {gen, check})
        cmd->add_option("--max-spec-size", max_spec_mib, "largest spec file read, in MiB")->capture_default_str()->check(CLI::Range(1, 1 << 20));

    VerifyOptions vopt;
    auto* verify = app.add_subcommand(
        "verify", "Compile the generated C with the system compiler and compare it with the reference model and the\n"
                  "reference solver (Eigen, SuiteSparse) on random scenarios, active constraints and a closed loop.\n"
                  "Prints the largest deviation per quantity; the last line is `verify: PASS` or `verify: FAIL <quantity>`.");
    verify->add_option("spec", vopt.spec_path, "spec file with an mpc section")->required();
    verify->add_option("--generated", vopt.generated_dir, "folder of generated sources to check (default: generate afresh)");
    verify->add_option("--cc", vopt.c_compiler, "C compiler")->capture_default_str();
    verify->add_flag("-v,--verbose", vopt.verbose, "print every closed-loop cycle");
    verify->add_option("--seed", vopt.seed, "seed of the scenarios")->capture_default_str();
    verify->add_option("--scenarios", vopt.scenarios, "random scenarios")->capture_default_str()->check(CLI::Range(1, 10000));
    verify->add_option("--ocp", vopt.ocp_states,
                       "only the converged-OCP check: this many states, every QP method, 50 SQP iterations against the "
                       "reference solver's multi-start (docs/formulation.md, \"Globalisation\")")
        ->check(CLI::Range(1, 10000));
    verify->add_option("--cycles", vopt.closed_loop_cycles, "closed-loop cycles on the model")->capture_default_str()->check(CLI::Range(100, 100000));

    CLI11_PARSE(app, argc, argv);
    if (*verify) {
        try {
            return run_verify(vopt);
        } catch (const std::bad_alloc&) {
            throw;
        } catch (const std::exception& e) {
            std::cerr << "verify: " << e.what() << "\n";
            return 2;
        }
    }

    Diagnostics diag;
    if (*gen && !check_output_path(out_dir, diag)) {
        print_errors(spec_path, diag);
        return 1;
    }
    const auto text = read_spec_file(spec_path, max_spec_mib << 20, diag);
    auto spec = text ? load_spec_text(*text, diag) : std::nullopt;
    if (!spec) {
        print_errors(spec_path, diag);
        return 1;
    }
    for (const auto& w : diag.warnings()) std::cerr << spec_path << ": warning: " << w.text() << "\n";
    if (*check) {
        std::cout << spec_path << ": OK (" << spec->name << ", spec hash " << spec->hash << ")\n";
        return 0;
    }
    if (!spec->mpc && (bindings.python || bindings.mex)) {
        diag.error(bindings.python ? "--python" : "--mex", "the bindings wrap the solver, and this spec has no \"mpc\" section");
        print_errors(spec_path, diag);
        return 1;
    }
    FileSet files;
    try {
        files = generate_files(*spec, bindings);
    } catch (const std::bad_alloc&) {
        throw;
    } catch (const std::exception& e) {
        std::cerr << "nmpcgen: internal error while emitting: " << e.what() << "\n";
        return 2;
    }
    if (!write_files(files, out_dir, diag)) {
        print_errors(spec_path, diag);
        return 1;
    }
    if (!quiet) {
        std::cout << "nmpcgen: " << spec->name << " (spec hash " << spec->hash << ") -> " << out_dir << "\n";
        for (const auto& [name, text] : files) std::cout << "  " << name << " (" << text.size() << " bytes)\n";
    }
    return 0;
}

// Running out of memory anywhere (a huge spec under a memory limit) is a message and exit code 2,
// not an abort.
int main(int argc, char** argv) {
    install_out_of_memory_exit();
    try {
        return run(argc, argv);
    } catch (const std::bad_alloc&) {
        exit_out_of_memory();
    }
}
