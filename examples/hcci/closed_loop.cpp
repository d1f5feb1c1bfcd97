// hcci_closed_loop: the generated HCCI NMPC controls the plant simulator (not the network) through the
// paper's experiment and writes summary.json, cycles.csv and summary_table.txt. See docs_closed_loop.md.
//
//   hcci_closed_loop [--cycles 650] [--seed 1] [--no-noise] [--mismatch NAME | --all-mismatch]
//                    [--mode sqp|rti] [--preview] [--warmup 100] [--spec FILE] [--out out/hcci]
//
// Every input is checked before anything is written: a bad value gets a message naming the flag and a
// nonzero exit status.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "closed_loop_core.hpp"

#ifndef HCCI_CL_DEFAULT_SPEC
#define HCCI_CL_DEFAULT_SPEC "specs/hcci.json"
#endif
#ifndef HCCI_CL_DEFAULT_TRAINING_REPORT
#define HCCI_CL_DEFAULT_TRAINING_REPORT "examples/hcci/training/training_report.json"
#endif

using nlohmann::json;

namespace {

std::string mismatch_help() {
    std::ostringstream h;
    h << "Plant mismatch cases (--mismatch; design note section 2.7):\n";
    for (const auto& n : hcci::mismatch_case_names()) h << "  " << n << ": " << hcci::mismatch_case_description(n) << "\n";
    return h.str();
}

// One row of the --all-mismatch table.
std::string mismatch_row(const std::string& name, const json& s) {
    const json& v = s["violations"];
    char buf[200];
    std::snprintf(buf, sizeof buf, "%-24s %9.3f %9.3f %9.1f %9d %8d %6d/%d/%d   %s\n", name.c_str(),
                  s["imep_rmse_bar"].get<double>(), s["ca50_rmse_cad"].get<double>(), v["nox"]["worst"].get<double>(),
                  v["nox"]["count"].get<int>(), s["misfire_cycles"].get<int>(), v["imep"]["count"].get<int>(),
                  v["ca50"]["count"].get<int>(), v["mprr"]["count"].get<int>(), s["goal"]["met"].get<bool>() ? "yes" : "no");
    return buf;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{
        "hcci_closed_loop: the generated HCCI NMPC controls the plant simulator through the experiment of "
        "Gordon et al. (IMEP steps within 1-6 bar, CA50 reference 6 CAD aTDC, 650 cycles). Writes "
        "DIR/summary.json, DIR/cycles.csv, DIR/summary_table.txt and prints the figures beside the paper's."};
    app.footer(mismatch_help());

    hcci_cl::Config cfg;
    std::string spec_path = HCCI_CL_DEFAULT_SPEC, out_dir = "out/hcci", mode = "sqp";
    std::string report_path = HCCI_CL_DEFAULT_TRAINING_REPORT;
    bool no_noise = false, all_mismatch = false;
    app.add_option("--spec", spec_path,
                   "spec JSON the solver was generated from (checked by its hash; to use another spec configure "
                   "with -DHCCI_CLOSED_LOOP_SPEC=FILE and rebuild)")
        ->capture_default_str()
        ->check(CLI::ExistingFile);
    app.add_option("--cycles", cfg.cycles, "controlled cycles")->capture_default_str()->check(CLI::Range(1, 10000000));
    app.add_option("--warmup", cfg.warmup_cycles, "cycles at the fixed warm-up point before the controller starts")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000000));
    // CLI11 would wrap "-4" into a huge unsigned seed: only plain decimal digits are accepted
    const CLI::Validator digits(
        [](std::string& v) {
            const bool ok = !v.empty() && v.size() <= 19 && v.find_first_not_of("0123456789") == std::string::npos;
            return ok ? std::string() : "'" + v + "' is not a non-negative integer (at most 19 digits)";
        },
        "UINT");
    app.add_option("--seed", cfg.seed, "plant noise seed")->capture_default_str()->check(digits);
    app.add_flag("--no-noise", no_noise, "plant without process and measurement noise");
    auto* mm = app.add_option("--mismatch", cfg.mismatch, "plant mismatch case (list below)")
                   ->capture_default_str()
                   ->check(CLI::IsMember(hcci::mismatch_case_names()));
    app.add_flag("--all-mismatch", all_mismatch,
                 "run the nominal case and every mismatch case, each into DIR/<case>/, and print one table")
        ->excludes(mm);
    app.add_option("--mode", mode, "sqp: full SQP per cycle; rti: real-time iteration (prepare + feedback)")
        ->capture_default_str()
        ->check(CLI::IsMember({"sqp", "rti"}));
    app.add_option("--rti-step-limit", cfg.rti_input_step_limit,
                   "with --mode rti: the feedback moves each planned input by at most this fraction of its range "
                   "(opt.rti_input_step_limit; 0: no limit; default: the spec's mpc.solver.rti_input_step_limit)")
        ->check(CLI::Range(0.0, 1.0));
    app.add_option("--rti-preparation-iterations", cfg.rti_preparation_iterations,
                   "with --mode rti: SQP iterations prepare() runs from the predicted state before it linearises "
                   "(opt.rti_preparation_iterations; 0: classic RTI; default: the spec's mpc.solver.rti_preparation_iterations)")
        ->check(CLI::Range(0, 10));
    app.add_flag("--preview", cfg.preview, "give the solver the future IMEP reference over the horizon");
    bool no_disturbance = false;
    app.add_flag("--no-disturbance", no_disturbance,
                 "switch the controller's output-disturbance estimate off (the spec's mpc.disturbance gains set to 0): "
                 "the paper's controller, without offset-free tracking");
    app.add_option("--out", out_dir, "output folder")->capture_default_str();
    auto* rep = app.add_option("--training-report", report_path,
                               "training report JSON (examples/hcci/training/train.py --report) for the model accuracy "
                               "rows; without it they read n/a")
                    ->capture_default_str();
    CLI11_PARSE(app, argc, argv);
    cfg.noise = !no_noise;
    cfg.disturbance = !no_disturbance;
    cfg.mode = mode == "rti" ? hcci_cl::Mode::rti : hcci_cl::Mode::sqp;

    // Everything that can be wrong with the input is checked here, before any output exists.
    if (std::filesystem::exists(out_dir) && !std::filesystem::is_directory(out_dir)) {
        std::cerr << "--out: '" << out_dir << "' exists and is not a folder\n";
        return 2;
    }
    if (rep->count() > 0 && !std::filesystem::exists(report_path)) {
        std::cerr << "--training-report: '" << report_path << "' does not exist\n";
        return 2;
    }
    hcci_cl::SpecInfo spec;
    json report;
    try {
        spec = hcci_cl::load_spec_info(spec_path);
    } catch (const std::exception& e) {
        std::cerr << "--spec: " << e.what() << "\n";
        return 2;
    }
    try {
        report = hcci_cl::load_training_report(report_path);
    } catch (const std::exception& e) {
        std::cerr << "--training-report: " << e.what() << "\n";
        return 2;
    }

    try {
        if (!all_mismatch) {
            const hcci_cl::Result r = hcci_cl::run_closed_loop(cfg, spec);
            const json s = hcci_cl::summarize(r, report);
            hcci_cl::write_outputs(out_dir, r, s);
            std::cout << hcci_cl::paper_table(s) << "wrote " << out_dir << "/summary.json, cycles.csv, summary_table.txt\n";
            return 0;
        }
        // Same seed for every case: the noise realisation is shared, so the rows differ by the mismatch
        // (noise_high scales one noise source).
        std::ostringstream table;
        table << "HCCI closed loop, every plant case: " << cfg.cycles << " cycles, noise "
              << (cfg.noise ? "on (seed " + std::to_string(cfg.seed) + ")" : "off") << ", " << mode
              << (spec.trained ? "" : "; spec UNTRAINED: figures are not meaningful") << "\n";
        table << "case                     IMEP RMSE CA50 RMSE worst NOx NOx > 300 misfires  other    met goal\n"
                 "                             [bar]     [CAD]     [ppm]  [cycles] [cycles]  (I/C/M)\n";
        json all = json::object();
        int met = 0, cases = 0;
        for (const auto& name : hcci::mismatch_case_names()) {
            cfg.mismatch = name;
            std::cerr << "running " << name << "\n";
            const hcci_cl::Result r = hcci_cl::run_closed_loop(cfg, spec);
            const json s = hcci_cl::summarize(r, report);
            hcci_cl::write_outputs((std::filesystem::path(out_dir) / name).string(), r, s);
            table << mismatch_row(name, s);
            ++cases;
            met += s["goal"]["met"].get<bool>() ? 1 : 0;
            all[name] = {{"imep_rmse_bar", s["imep_rmse_bar"]}, {"ca50_rmse_cad", s["ca50_rmse_cad"]},
                         {"nox_worst_ppm", s["violations"]["nox"]["worst"]}, {"violations_total", s["violations_total"]},
                         {"violations", s["violations"]}, {"goal_met", s["goal"]["met"]},
                         {"misfire_cycles", s["misfire_cycles"]}, {"solve_time_us", s["solve_time_us"]}};
        }
        table << "NOx > 300: measured cycles above the experiment's 300 ppm limit; other: cycles outside IMEP 1-6 bar / "
                 "CA50 0-17 CAD / MPRR <= 15 bar/CAD (measured); goal: IMEP RMSE <= 0.133 bar, CA50 RMSE <= 1.83 CAD "
                 "and no NOx cycle above 300 ppm\n"
              << met << " of " << cases << " goals met\n";
        all = {{"cases", all}, {"goals_met", met}, {"case_count", cases}};
        std::filesystem::create_directories(out_dir);
        const std::string tpath = (std::filesystem::path(out_dir) / "mismatch_table.txt").string();
        const std::string jpath = (std::filesystem::path(out_dir) / "mismatch_summary.json").string();
        std::ofstream(tpath) << table.str();
        std::ofstream(jpath) << all.dump(1) << "\n";
        std::cout << table.str() << "wrote " << out_dir << "/<case>/, " << tpath << ", " << jpath << "\n";
        return 0;
    } catch (const hcci_cl::HardBoundViolation& e) {
        std::cerr << "hcci_closed_loop: HARD BOUND VIOLATED: " << e.what() << "\n";
        return 3;
    } catch (const std::exception& e) {
        std::cerr << "hcci_closed_loop: " << e.what() << "\n";
        return 1;
    }
}
