// hcci_plant_speed: measures plant cycles per second on one core (not a test).
// Usage: hcci_plant_speed [cycles]   (default 2,000,000)
#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "excitation.hpp"
#include "hcci_plant.hpp"

int main(int argc, char** argv) {
    long long n = 2000000;
    if (argc > 1) {
        n = std::atoll(argv[1]);
        if (n <= 0) {
            std::fprintf(stderr, "hcci_plant_speed: cycles must be a positive number\n");
            return 2;
        }
    }
    // Inputs precomputed so that only the plant is timed.
    hcci::Excitation ex(1);
    constexpr int kInputs = 65536;
    static hcci::Actuation inputs[kInputs];
    for (auto& u : inputs) u = ex.next().u;

    for (bool noise : {true, false}) {
        hcci::Plant plant(hcci::PlantConfig{1, noise, "nominal"});
        double checksum = 0.0;
        const auto t0 = std::chrono::steady_clock::now();
        for (long long k = 0; k < n; ++k) checksum += plant.step(inputs[k % kInputs]).imep_bar;
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::printf("noise %-3s: %lld cycles in %.3f s = %.0f cycles/s (%.2f us/cycle; checksum %.6g)\n",
                    noise ? "on" : "off", n, s, static_cast<double>(n) / s, 1e6 * s / static_cast<double>(n),
                    checksum);
    }
    return 0;
}
