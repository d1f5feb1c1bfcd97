// noise_floor: how small can a one-step-ahead prediction error on the collected data be?
//
// Re-runs exactly the loop of hcci_collect_data (same seed: plant, excitation, supervisor) and, before
// every cycle k, copies the plant's true physical state and simulates that one cycle M more times
// with independent noise. The spread of those M outcomes is the part of y(k) that no model can
// predict even if it knew the full state x(k-1) and the inputs u(k):
//     floor RMSE = sqrt(mean_k Var[y(k) | x(k-1), u(k)]).
// The network only sees measured IMEP/CA50 of the past, so its real floor is somewhat higher; this is
// a lower bound. Results are written as JSON for train.py --noise-floor.
//
// Build (not part of the CMake tree on purpose: it is a one-off analysis tool):
//   g++ -O2 -std=c++17 -I../plant noise_floor.cpp ../plant/hcci_plant.cpp ../plant/excitation.cpp -o noise_floor
// Usage:
//   noise_floor --cycles 65000 --seed 0 --draws 200 --train-fraction 0.85 --out floor.json
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "excitation.hpp"
#include "hcci_plant.hpp"

namespace {

struct Acc {  // accumulates conditional variances and the squared error of the conditional mean
    double var[4] = {0, 0, 0, 0};
    double sq_mean_err[4] = {0, 0, 0, 0};
    long n = 0;
};

}  // namespace

int main(int argc, char** argv) {
    long cycles = 65000, draws = 200;
    unsigned long long seed = 0;
    double train_fraction = 0.85;
    std::string out;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string f = argv[i], v = argv[i + 1];
        if (f == "--cycles") cycles = std::atol(v.c_str());
        else if (f == "--seed") seed = std::strtoull(v.c_str(), nullptr, 10);
        else if (f == "--draws") draws = std::atol(v.c_str());
        else if (f == "--train-fraction") train_fraction = std::atof(v.c_str());
        else if (f == "--out") out = v;
        else { std::fprintf(stderr, "noise_floor: unknown flag %s\n", f.c_str()); return 2; }
    }
    if (out.empty() || cycles < 10 || draws < 2) {
        std::fprintf(stderr, "usage: noise_floor --cycles N --seed S --draws M --train-fraction F --out FILE.json\n");
        return 2;
    }

    hcci::Plant plant(hcci::PlantConfig{seed, true, "nominal"});
    hcci::Excitation excitation(seed);
    hcci::Supervisor supervisor;
    // Independent noise stream for the Monte Carlo copies (seed far from the data's).
    hcci::Plant mc(hcci::PlantConfig{seed + 0x9E3779B97F4A7C15ULL, true, "nominal"});

    // Same split rule as train.py: cycles [0, n_train) are training, the model's rows start at k = 1.
    const long n_train = std::lround(train_fraction * static_cast<double>(cycles));
    // acc[0..1]: all rows of training / validation; acc[2..3]: only rows flagged neither by the
    // supervisor nor as misfire/partial burn (the same subset train.py reports as "clean").
    Acc acc[4];
    std::vector<double> ys(4 * static_cast<size_t>(draws));
    for (long k = 0; k < cycles; ++k) {
        const hcci::ExcitationSample ex = excitation.next();
        const hcci::Actuation u = supervisor.apply(ex.u);
        const hcci::PlantState before = plant.state();
        const hcci::CycleOutput y = plant.step(u);
        const bool flagged = supervisor.observe(y) || y.misfire || y.partial_burn;
        if (k == 0) continue;
        double mean[4] = {0, 0, 0, 0};
        for (long m = 0; m < draws; ++m) {
            mc.set_state(before);
            const hcci::CycleOutput z = mc.step(u);
            const double v[4] = {z.imep_bar, z.ca50_cad, z.nox_ppm, z.mprr_bar_per_cad};
            for (int i = 0; i < 4; ++i) { ys[4 * m + i] = v[i]; mean[i] += v[i] / draws; }
        }
        const double meas[4] = {y.imep_bar, y.ca50_cad, y.nox_ppm, y.mprr_bar_per_cad};
        const int part = k < n_train ? 0 : 1;
        for (int which = 0; which < (flagged ? 1 : 2); ++which) {
            Acc& a = acc[part + 2 * which];
            for (int i = 0; i < 4; ++i) {
                double s = 0;
                for (long m = 0; m < draws; ++m) s += (ys[4 * m + i] - mean[i]) * (ys[4 * m + i] - mean[i]);
                a.var[i] += s / (draws - 1);
                a.sq_mean_err[i] += (meas[i] - mean[i]) * (meas[i] - mean[i]);
            }
            ++a.n;
        }
    }

    FILE* f = std::fopen(out.c_str(), "w");
    if (!f) { std::fprintf(stderr, "noise_floor: cannot write %s\n", out.c_str()); return 1; }
    const char* names[4] = {"imep", "ca50", "nox", "mprr"};
    std::fprintf(f, "{\n \"what\": \"one-step noise floor: sqrt(mean conditional variance of the measured output given the true plant state and inputs)\",\n");
    std::fprintf(f, " \"cycles\": %ld, \"seed\": %llu, \"draws\": %ld, \"train_fraction\": %.6g,\n", cycles, seed, draws, train_fraction);
    const char* parts[4] = {"training", "validation", "training_clean", "validation_clean"};
    for (int p = 0; p < 4; ++p) {
        std::fprintf(f, " \"%s\": {", parts[p]);
        for (int i = 0; i < 4; ++i)
            std::fprintf(f, "%s\"%s\": {\"floor_rmse\": %.6g, \"conditional_mean_rmse\": %.6g}", i ? ", " : "", names[i],
                         std::sqrt(acc[p].var[i] / acc[p].n), std::sqrt(acc[p].sq_mean_err[i] / acc[p].n));
        std::fprintf(f, ", \"rows\": %ld}%s\n", acc[p].n, p < 3 ? "," : "");
    }
    std::fprintf(f, "}\n");
    std::fclose(f);
    for (int p = 0; p < 4; ++p) {
        std::printf("%-17s", parts[p]);
        for (int i = 0; i < 4; ++i) std::printf("  %s %.4g", names[i], std::sqrt(acc[p].var[i] / acc[p].n));
        std::printf("\n");
    }
    return 0;
}
