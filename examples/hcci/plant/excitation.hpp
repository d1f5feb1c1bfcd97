// Excitation for data collection and the test-bench safety supervisor (design note section 3).
//
// Excitation: one multi-level APRBS per input, re-drawn in blocks of 2000 cycles. Each block draws a
// hold-time regime from {[1,5], [3,15], [10,40], [30,120]} cycles (hold lengths log-uniform inside
// it: frequency modulation) and, with probability 0.5, the full amplitude range, otherwise a random
// band of 15-40 % of the range (amplitude modulation); levels are uniform in the band.
//   DOI_fuel in [0.35, 1.5] ms, successive levels at most 0.3 ms apart;
//   DOI_water in [0, 1] ms;
//   NVO = nvo_feedforward(DOI_fuel, DOI_water) + offset, offset an APRBS in [-12, +9] CAD,
//   clipped to [150, 360].
//
// Supervisor: after a cycle with MPRR > 12 bar/CAD or CA50 < -2 CAD (knock / early) it nudges
// NVO by -6 CAD and water by +0.2 ms; after IMEP < 0.5 bar or CA50 > 18 CAD (misfire / late) by
// +6 CAD and -0.2 ms. Corrections are capped at +-15 CAD and +-0.5 ms and decay by x0.8 per cycle.
// The intervention cycle and the 5 cycles after it are flagged.
#pragma once

#include <cstdint>

#include "hcci_plant.hpp"

namespace hcci {

// Multi-level APRBS with block-wise re-drawn hold regime and amplitude band.
class Aprbs {
public:
    Aprbs(double lo, double hi, double max_step, std::uint64_t seed, int block_cycles = 2000);
    double next();  // level of the next cycle
    bool stepped() const { return stepped_; }  // the last next() started a new level

private:
    void new_block();
    double lo_, hi_, max_step_;
    int block_cycles_;
    NormalSource rng_;
    int block_left_ = 0;
    int hold_left_ = 0;
    int hold_min_ = 1, hold_max_ = 5;
    double band_lo_ = 0.0, band_hi_ = 0.0;
    double level_ = 0.0;
    bool has_level_ = false;
    bool stepped_ = false;
};

struct ExcitationSample {
    Actuation u;              // excitation before the supervisor (NVO includes the feed-forward map)
    double nvo_offset_cad = 0.0;
    bool step_change = false;  // any input started a new level this cycle
};

class Excitation {
public:
    explicit Excitation(std::uint64_t seed);
    ExcitationSample next();

private:
    Aprbs fuel_, water_, offset_;
};

class Supervisor {
public:
    // Inputs actually applied in the coming cycle: excitation plus the current corrections, clipped
    // to the hardware ranges.
    Actuation apply(const Actuation& raw) const;
    // Feeds the measured outputs of the cycle just run. Returns true if that cycle is flagged.
    bool observe(const CycleOutput& y);
    double nvo_correction_cad() const { return c_nvo_; }
    double water_correction_ms() const { return c_water_; }
    bool intervened() const { return intervened_; }  // the last observe() triggered a nudge

private:
    double c_nvo_ = 0.0, c_water_ = 0.0;
    int flag_left_ = 0;
    bool intervened_ = false;
};

}  // namespace hcci
