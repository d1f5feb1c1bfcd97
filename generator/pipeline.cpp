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

// A soft output bound that the model's own outputs at the spec's test vectors (its operating points)
// already violate at a quarter of them or more is probably a wrong bound: the optimiser pays for it at
// every such point and trades the tracking against a prediction it cannot change (HCCI: NOx >= 0 with
// predictions of -1.7 ppm at low load). Test vectors recorded under excitation leave the safe band now
// and then (HCCI: IMEP, CA50 at 4-6 % of the steps), which is what the bounds are for: no warning.
void warn_soft_bounds_at_test_vectors(const Spec& s, Diagnostics& d) {
    if (!s.mpc) return;
    for (size_t i = 0; i < s.mpc->outputs.size(); ++i) {
        const MpcOutput& o = s.mpc->outputs[i];
        if (!o.soft || o.index < 0) continue;
        for (int side = 0; side < 2; ++side) {
            const std::optional<double>& bound = side == 0 ? o.lower : o.upper;
            if (!bound) continue;
            size_t steps = 0, outside = 0;
            double worst = *bound;
            for (const TestVector& t : s.test_vectors)
                for (const auto& y : t.outputs) {
                    if (static_cast<size_t>(o.index) >= y.size()) continue;
                    const double v = y[static_cast<size_t>(o.index)];
                    ++steps;
                    if (side == 0 ? v < *bound : v > *bound) {
                        ++outside;
                        if (side == 0 ? v < worst : v > worst) worst = v;
                    }
                }
            if (outside == 0 || 4 * outside < steps) continue;
            char buf[400];
            std::snprintf(buf, sizeof buf,
                          "soft bound %g is active at %zu of the %zu test-vector steps (the model's output there "
                          "reaches %.4g): the optimiser pays this penalty at the spec's own operating points; "
                          "check that the bound is meant",
                          *bound, outside, steps, worst);
            d.warning("mpc.outputs[" + std::to_string(i) + "]." + (side == 0 ? "lower" : "upper"), buf);
        }
    }
}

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
    warn_soft_bounds_at_test_vectors(*spec, d);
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
