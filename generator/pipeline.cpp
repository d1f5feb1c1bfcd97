#include "pipeline.hpp"

#include <cstdio>

#include "emit_solver.hpp"
#include "model_ir.hpp"
#include "ocp_ir.hpp"
#include "reference_model.hpp"
#include "spec_parse.hpp"
#include "spec_validate.hpp"

namespace nmpcgen {

const char* const kGeneratorVersion = "0.1.0";

namespace {

std::optional<Spec> finish_loading(std::optional<Spec> spec, Diagnostics& d) {
    if (!spec) return std::nullopt;
    if (!validate_spec(*spec, d)) return std::nullopt;
    // A spec whose weights do not reproduce its own test vectors is refused: it would mean the exporter
    // and this generator disagree about what the network computes.
    ReferenceModel ref(*spec);
    for (size_t t = 0; t < spec->test_vectors.size(); ++t) {
        const double dev = ref.test_vector_deviation(spec->test_vectors[t]);
        if (!(dev <= spec->test_vectors[t].tolerance)) {
            char buf[160];
            std::snprintf(buf, sizeof buf, "the weights do not reproduce these outputs: deviation %.3g > tolerance %.3g",
                          dev, spec->test_vectors[t].tolerance);
            d.error("test_vectors[" + std::to_string(t) + "].outputs", buf);
        }
    }
    if (!d.ok()) return std::nullopt;
    return spec;
}

}  // namespace

std::optional<Spec> load_spec(const std::string& path, Diagnostics& d) {
    return finish_loading(parse_spec_file(path, d), d);
}

std::optional<Spec> load_spec_text(const std::string& text, Diagnostics& d) {
    return finish_loading(parse_spec(text, d), d);
}

FileSet generate_files(const Spec& spec, const BindingOptions& bindings) {
    const ModelIR ir = build_model_ir(spec);
    EmitInfo info{kGeneratorVersion, spec.hash};
    FileSet files;
    emit_model(ir, info, files);
    if (spec.mpc) {
        const OcpIR ocp = build_ocp_ir(spec, ir);
        emit_solver(ir, ocp, info, bindings, files);
        emit_bindings(ir, ocp, info, bindings, files);
    }
    kainjow::mustache::data d = common_data(ir, info);
    kainjow::mustache::data sources{kainjow::mustache::data::type::list};
    for (const std::string& file : compiled_sources(ir.name, spec.mpc.has_value())) {
        kainjow::mustache::data e;
        e.set("file", file);
        sources.push_back(e);
    }
    d.set("sources", sources);
    d.set("example", spec.mpc.has_value());
    d.set("python", spec.mpc && bindings.python);
    d.set("mex", spec.mpc && bindings.mex);
    files["CMakeLists.txt"] = render_template_standalone("CMakeLists.txt.mustache", d);
    return files;
}

}  // namespace nmpcgen
