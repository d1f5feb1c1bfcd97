#include "excitation.hpp"

#include <algorithm>
#include <cmath>

namespace hcci {

namespace {

// Independent stream seeds derived from one user seed (SplitMix64 finaliser).
std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t stream) {
    std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * (stream + 1);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

}  // namespace

Aprbs::Aprbs(double lo, double hi, double max_step, std::uint64_t seed, int block_cycles)
    : lo_(lo), hi_(hi), max_step_(max_step), block_cycles_(block_cycles), rng_(seed) {}

void Aprbs::new_block() {
    static const int kRegimes[4][2] = {{1, 5}, {3, 15}, {10, 40}, {30, 120}};
    const int r = std::min(static_cast<int>(rng_.uniform() * 4.0), 3);
    hold_min_ = kRegimes[r][0];
    hold_max_ = kRegimes[r][1];
    const double range = hi_ - lo_;
    if (rng_.uniform() < 0.5) {
        band_lo_ = lo_;
        band_hi_ = hi_;
    } else {
        const double width = (0.15 + 0.25 * rng_.uniform()) * range;
        band_lo_ = lo_ + rng_.uniform() * (range - width);
        band_hi_ = band_lo_ + width;
    }
    block_left_ = block_cycles_;
    hold_left_ = 0;  // a new block starts with a new level
}

double Aprbs::next() {
    if (block_left_ <= 0) new_block();
    stepped_ = false;
    if (hold_left_ <= 0) {
        double level = band_lo_ + rng_.uniform() * (band_hi_ - band_lo_);
        if (has_level_ && max_step_ > 0.0) level = std::clamp(level, level_ - max_step_, level_ + max_step_);
        level_ = std::clamp(level, lo_, hi_);
        has_level_ = true;
        stepped_ = true;
        // Log-uniform hold length in [hold_min, hold_max].
        const double lh = std::log(static_cast<double>(hold_min_)) +
                          rng_.uniform() * (std::log(hold_max_ + 1.0) - std::log(static_cast<double>(hold_min_)));
        hold_left_ = std::clamp(static_cast<int>(std::floor(std::exp(lh))), hold_min_, hold_max_);
    }
    --hold_left_;
    --block_left_;
    return level_;
}

Excitation::Excitation(std::uint64_t seed)
    : fuel_(0.35, 1.5, 0.3, mix_seed(seed, 1)),
      water_(0.0, 1.0, 0.0, mix_seed(seed, 2)),
      offset_(-12.0, 9.0, 0.0, mix_seed(seed, 3)) {}

ExcitationSample Excitation::next() {
    ExcitationSample s;
    s.u.doi_fuel_ms = fuel_.next();
    s.u.doi_water_ms = water_.next();
    s.nvo_offset_cad = offset_.next();
    s.u.nvo_cad = std::clamp(nvo_feedforward(s.u.doi_fuel_ms, s.u.doi_water_ms) + s.nvo_offset_cad, 150.0, 360.0);
    s.step_change = fuel_.stepped() || water_.stepped() || offset_.stepped();
    return s;
}

Actuation Supervisor::apply(const Actuation& raw) const {
    Actuation u = raw;
    u.nvo_cad = std::clamp(raw.nvo_cad + c_nvo_, 150.0, 360.0);
    u.doi_water_ms = std::clamp(raw.doi_water_ms + c_water_, 0.0, 1.0);
    u.doi_fuel_ms = std::clamp(raw.doi_fuel_ms, 0.0, 1.5);
    return u;
}

bool Supervisor::observe(const CycleOutput& y) {
    c_nvo_ *= 0.8;
    c_water_ *= 0.8;
    intervened_ = false;
    if (y.mprr_bar_per_cad > 12.0 || y.ca50_cad < -2.0) {  // knock or too early
        c_nvo_ -= 6.0;
        c_water_ += 0.2;
        intervened_ = true;
    }
    if (y.imep_bar < 0.5 || y.ca50_cad > 18.0) {  // misfire or too late
        c_nvo_ += 6.0;
        c_water_ -= 0.2;
        intervened_ = true;
    }
    c_nvo_ = std::clamp(c_nvo_, -15.0, 15.0);
    c_water_ = std::clamp(c_water_, -0.5, 0.5);
    if (intervened_) {
        flag_left_ = 5;
        return true;
    }
    if (flag_left_ > 0) {
        --flag_left_;
        return true;
    }
    return false;
}

}  // namespace hcci
