#include "hcci_scenario.hpp"

namespace ecusim {

namespace {
hcci::PlantConfig plant_config(const ScenarioConfig& c) {
    hcci::PlantConfig p;
    p.seed = c.seed;
    p.noise = c.noise;
    p.mismatch = c.mismatch;
    return p;
}
}  // namespace

Scenario::Scenario(const ScenarioConfig& c) : cfg_(c), plant_(plant_config(c)) {
    auto s = std::make_unique<NMPC(solver)>();
    NMPC(solver_init)(s.get());
    for (int o = 0; o < NY; ++o) {
        default_ref_[o] = s->y_ref[0][o];
        w_y_[o] = s->w_y[o];
    }
    for (int j = 0; j < NU; ++j) {
        lo_[j] = s->g_lower[j];
        hi_[j] = s->g_upper[j];
    }
    u_open_[0] = 0.9;
    u_open_[1] = 0.3;
    u_open_[2] = hcci::nvo_feedforward(0.9, 0.3);
}

void Scenario::step(const double u_cmd[NU], double y[NY], double u_applied[NU]) {
    hcci::Actuation a;
    a.doi_fuel_ms = u_cmd[0];
    a.doi_water_ms = u_cmd[1];
    a.nvo_cad = u_cmd[2];
    const hcci::CycleOutput out = plant_.step(a);
    y[0] = out.imep_bar;
    y[1] = out.ca50_cad;
    y[2] = out.nox_ppm;
    y[3] = out.mprr_bar_per_cad;
    u_applied[0] = out.applied.doi_fuel_ms;
    u_applied[1] = out.applied.doi_water_ms;
    u_applied[2] = out.applied.nvo_cad;
}

void Scenario::open_loop_input(double u[NU]) const {
    for (int j = 0; j < NU; ++j) u[j] = u_open_[j];
}

void Scenario::reference(long k, double yref[NY]) const {
    static const double imep_steps[4] = {3.0, 3.6, 2.6, 3.2};  // bar, 150 cycles each
    for (int o = 0; o < NY; ++o) yref[o] = default_ref_[o];
    yref[0] = imep_steps[(k / 150) % 4];
}

void Scenario::horizon_reference(long k, double yref[NREF * NY]) const {
    for (int i = 0; i < NREF; ++i) reference(k + 1 + i, yref + i * NY);
}

}  // namespace ecusim
