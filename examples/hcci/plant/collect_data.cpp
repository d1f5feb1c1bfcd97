// hcci_collect_data: runs the HCCI plant for consecutive cycles under the APRBS excitation with the
// safety supervisor and writes one CSV row per cycle.
//
// Usage:
//   hcci_collect_data --cycles 65000 --seed 0 --out FILE.csv [--mismatch NAME] [--no-noise]
//
// CSV format (comma-separated, one header line, then one line per cycle, '.' as decimal point):
//   cycle             cycle index k, 0-based
//   doi_fuel_ms       applied fuel injection duration [ms]
//   doi_water_ms      applied water injection duration [ms] (after the supervisor)
//   nvo_cad           applied negative valve overlap [CAD] (after the supervisor)
//   imep_bar          measured net IMEP of cycle k [bar]
//   ca50_cad_atdc     measured CA50 of cycle k [CAD after firing TDC]
//   nox_ppm           measured engine-out NOx of cycle k [ppm]
//   mprr_bar_per_cad  measured maximum pressure-rise rate of cycle k [bar/CAD]
//   flag_supervisor   1 if cycle k triggered a supervisor intervention or lies within the 5 cycles
//                     after one (mask from the training loss, keep in the input sequence)
//   flag_misfire      1 if cycle k did not autoignite (spark-assist fallback burn) or burned
//                     partially (combustion efficiency below 80 % of its maximum)
//   flag_step         1 if any excitation input started a new APRBS level in cycle k
// The inputs of row k are those applied in cycle k and the outputs are the response of cycle k, so
// the network features of cycle k are [imep(k-1), ca50(k-1), doi_fuel(k), doi_water(k), nvo(k)].
//
// Bad arguments: a message naming the flag on stderr, exit code 2, no file written.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "excitation.hpp"
#include "hcci_plant.hpp"

namespace {

struct Args {
    long long cycles = 65000;
    std::uint64_t seed = 0;
    std::string out;
    std::string mismatch = "nominal";
    bool noise = true;
};

[[noreturn]] void usage_error(const std::string& msg) {
    std::cerr << "hcci_collect_data: " << msg << "\n"
              << "usage: hcci_collect_data --cycles N --seed S --out FILE.csv [--mismatch NAME] [--no-noise]\n";
    std::exit(2);
}

bool parse_uint(const std::string& s, unsigned long long& v) {
    if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos || s.size() > 19) return false;
    v = std::stoull(s);
    return true;
}

Args parse(int argc, char** argv) {
    Args a;
    bool have_out = false;
    for (int i = 1; i < argc; ++i) {
        const std::string f = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc) usage_error("flag " + f + " needs a value");
            return argv[++i];
        };
        if (f == "--cycles") {
            const std::string v = value();
            unsigned long long n = 0;
            if (!parse_uint(v, n) || n == 0 || n > 100000000ull)
                usage_error("--cycles expects a whole number from 1 to 100000000, got '" + v + "'");
            a.cycles = static_cast<long long>(n);
        } else if (f == "--seed") {
            const std::string v = value();
            unsigned long long n = 0;
            if (!parse_uint(v, n)) usage_error("--seed expects a non-negative whole number, got '" + v + "'");
            a.seed = n;
        } else if (f == "--out") {
            a.out = value();
            if (a.out.empty()) usage_error("--out expects a file name");
            have_out = true;
        } else if (f == "--mismatch") {
            a.mismatch = value();
            try {
                (void)hcci::apply_mismatch(a.mismatch);
            } catch (const std::invalid_argument& e) {
                usage_error(std::string("--mismatch: ") + e.what());
            }
        } else if (f == "--no-noise") {
            a.noise = false;
        } else if (f == "--help" || f == "-h") {
            std::cout << "usage: hcci_collect_data --cycles N --seed S --out FILE.csv [--mismatch NAME] [--no-noise]\n"
                         "mismatch cases:\n";
            for (const auto& n : hcci::mismatch_case_names())
                std::cout << "  " << n << ": " << hcci::mismatch_case_description(n) << "\n";
            std::exit(0);
        } else {
            usage_error("unknown flag '" + f + "'");
        }
    }
    if (!have_out) usage_error("missing required flag --out");
    return a;
}

double percentile(std::vector<double> v, double q) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    const double x = q * (v.size() - 1);
    const size_t i = static_cast<size_t>(x);
    const size_t j = std::min(i + 1, v.size() - 1);
    return v[i] + (x - i) * (v[j] - v[i]);
}

}  // namespace

int main(int argc, char** argv) {
    const Args args = parse(argc, argv);

    hcci::Plant plant(hcci::PlantConfig{args.seed, args.noise, args.mismatch});
    hcci::Excitation excitation(args.seed);
    hcci::Supervisor supervisor;

    const size_t n = static_cast<size_t>(args.cycles);
    std::vector<double> fuel(n), water(n), nvo(n), imep(n), ca50(n), nox(n), mprr(n);
    std::vector<char> flag_sup(n), flag_mis(n), flag_step(n);

    const auto t0 = std::chrono::steady_clock::now();
    for (size_t k = 0; k < n; ++k) {
        const hcci::ExcitationSample ex = excitation.next();
        const hcci::Actuation u = supervisor.apply(ex.u);
        const hcci::CycleOutput y = plant.step(u);
        flag_sup[k] = supervisor.observe(y) ? 1 : 0;
        flag_mis[k] = (y.misfire || y.partial_burn) ? 1 : 0;
        flag_step[k] = ex.step_change ? 1 : 0;
        fuel[k] = y.applied.doi_fuel_ms;
        water[k] = y.applied.doi_water_ms;
        nvo[k] = y.applied.nvo_cad;
        imep[k] = y.imep_bar;
        ca50[k] = y.ca50_cad;
        nox[k] = y.nox_ppm;
        mprr[k] = y.mprr_bar_per_cad;
    }
    const double sim_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    std::ostringstream csv;
    csv << "cycle,doi_fuel_ms,doi_water_ms,nvo_cad,imep_bar,ca50_cad_atdc,nox_ppm,mprr_bar_per_cad,"
           "flag_supervisor,flag_misfire,flag_step\n";
    char line[256];
    for (size_t k = 0; k < n; ++k) {
        std::snprintf(line, sizeof line, "%zu,%.4f,%.4f,%.3f,%.4f,%.3f,%.2f,%.4f,%d,%d,%d\n", k, fuel[k], water[k],
                      nvo[k], imep[k], ca50[k], nox[k], mprr[k], flag_sup[k], flag_mis[k], flag_step[k]);
        csv << line;
    }
    {
        std::ofstream f(args.out, std::ios::binary);
        if (!f) {
            std::cerr << "hcci_collect_data: --out: cannot open '" << args.out << "' for writing\n";
            return 1;
        }
        f << csv.str();
        if (!f) {
            std::cerr << "hcci_collect_data: --out: write to '" << args.out << "' failed\n";
            return 1;
        }
    }
    const double total_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    auto frac = [&](auto pred) {
        size_t c = 0;
        for (size_t k = 0; k < n; ++k) c += pred(k) ? 1 : 0;
        return 100.0 * static_cast<double>(c) / static_cast<double>(n);
    };
    std::printf("hcci_collect_data: %zu cycles, seed %llu, mismatch %s, noise %s -> %s\n", n,
                static_cast<unsigned long long>(args.seed), args.mismatch.c_str(), args.noise ? "on" : "off",
                args.out.c_str());
    std::printf("%-16s %9s %9s %9s %9s %9s\n", "signal", "5%", "median", "95%", "min", "max");
    auto row = [&](const char* name, const std::vector<double>& v) {
        std::printf("%-16s %9.3f %9.3f %9.3f %9.3f %9.3f\n", name, percentile(v, 0.05), percentile(v, 0.5),
                    percentile(v, 0.95), *std::min_element(v.begin(), v.end()), *std::max_element(v.begin(), v.end()));
    };
    row("DOI_f [ms]", fuel);
    row("DOI_w [ms]", water);
    row("NVO [CAD]", nvo);
    row("IMEP [bar]", imep);
    row("CA50 [CAD]", ca50);
    row("NOx [ppm]", nox);
    row("MPRR [bar/CAD]", mprr);
    std::printf("NOx 99th percentile: %.1f ppm\n", percentile(nox, 0.99));
    std::printf("CA50 in [0, 17]:        %6.2f %%\n", frac([&](size_t k) { return ca50[k] >= 0.0 && ca50[k] <= 17.0; }));
    std::printf("IMEP in [1, 6]:         %6.2f %%\n", frac([&](size_t k) { return imep[k] >= 1.0 && imep[k] <= 6.0; }));
    std::printf("NOx <= 500 ppm:         %6.2f %%\n", frac([&](size_t k) { return nox[k] <= 500.0; }));
    std::printf("MPRR <= 15 bar/CAD:     %6.2f %%\n", frac([&](size_t k) { return mprr[k] <= 15.0; }));
    std::printf("IMEP < 0.5 (misfire or partial burn): %6.2f %%\n", frac([&](size_t k) { return imep[k] < 0.5; }));
    std::printf("plant misfire/partial-burn flag:      %6.2f %%\n", frac([&](size_t k) { return flag_mis[k] != 0; }));
    std::printf("supervisor-flagged:                   %6.2f %%\n", frac([&](size_t k) { return flag_sup[k] != 0; }));
    std::printf("runtime: %.3f s simulation (%.0f cycles/s), %.3f s including the CSV\n", sim_s,
                static_cast<double>(n) / sim_s, total_s);
    return 0;
}
