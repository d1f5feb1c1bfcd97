// HCCI plant: implementation of the cycle map (see hcci_plant.hpp and README.md).
//
// Speed: the design evaluates every cycle on a 0.25 CAD crank grid. Here the per-cycle work avoids
// crank-angle loops:
//  - Start of combustion: with the motored compression p, T ~ (V_IVC/V)^kappa, the Livengood-Wu
//    integral factors into C(p_IVC, phi, chi_O2, noise) * F(beta, theta) with beta = (E/R)/T_IVC
//    the only nonlinear parameter. ln F(beta, theta) is tabulated once per geometry (trapezoid rule on
//    the design's 0.25 CAD grid) and interpolated linearly in beta and theta.
//  - Work: integrating p dV by parts gives the closed form
//      W = W_compression + W_motored expansion + (1 - f_ht) Q * integral (1 - (V/V_EVO)^(gamma-1)) dx_b,
//    and the last integral, like MPRR, peak pressure and peak temperature, is evaluated on 40
//    Wiebe-adapted points spanning the burn only (with parabolic refinement of the maxima).
#include "hcci_plant.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <mutex>
#include <sstream>
#include <stdexcept>

namespace hcci {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kAtm = 101325.0;
constexpr double kMolarAir = 28.8;     // g/mol, also used for the residual
constexpr double kMolarFuel = 114.2;   // iso-octane surrogate
constexpr double kMolarWater = 18.015;
constexpr double kO2PerFuel = 12.5;    // mol O2 per mol fuel
constexpr double kO2MassPerFuel = 3.51;  // g O2 per g fuel
constexpr double kMolesGainPerFuel = 3.5;  // C8H18 + 12.5 O2 -> 8 CO2 + 9 H2O

struct Geometry {
    double area = 0.0, crank_r = 0.0, rod_l = 0.0, v_clear = 0.0, v_disp = 0.0;
    explicit Geometry(const PlantParams& p) {
        area = kPi / 4.0 * p.bore_m * p.bore_m;
        crank_r = p.stroke_m / 2.0;
        rod_l = crank_r / p.crank_rod_ratio;
        v_disp = area * p.stroke_m;
        v_clear = v_disp / (p.compression_ratio - 1.0);
    }
    // Slider-crank volume [m^3] at theta [deg] from a TDC.
    double volume(double theta_deg) const {
        const double t = theta_deg * kDegToRad;
        const double s = std::sin(t);
        const double q = crank_r / rod_l;
        return v_clear + area * (crank_r * (1.0 - std::cos(t)) + rod_l * (1.0 - std::sqrt(1.0 - q * q * s * s)));
    }
    // dV/dtheta [m^3 per deg].
    double dvolume(double theta_deg) const {
        const double t = theta_deg * kDegToRad;
        const double s = std::sin(t);
        const double c = std::cos(t);
        const double q = crank_r / rod_l;
        return area * crank_r * s * (1.0 + q * c / std::sqrt(1.0 - q * q * s * s)) * kDegToRad;
    }
};

double clamp(double x, double lo, double hi) { return std::min(std::max(x, lo), hi); }

}  // namespace

// ------------------------------------------------------------------------------------------------
// Precomputed tables.

struct PlantTables {
    // Crank table on [-180, 180] deg: V, dV/dtheta, V^(gamma-1).
    static constexpr double kCrankLo = -180.0;
    static constexpr double kCrankStep = 0.05;
    int n_crank = 0;
    std::vector<double> vol, dvol, volg;

    // Ignition table: ln F(beta, theta), theta from IVC in steps of 0.25 deg to kIgnEnd.
    static constexpr double kIgnStep = 0.25;
    static constexpr double kIgnEnd = 30.0;
    static constexpr double kBetaLo = 12.0;   // T_IVC = 1000 K at E/R = 12000 K
    static constexpr double kBetaHi = 48.0;   // T_IVC = 250 K
    static constexpr double kBetaStep = 0.1;
    double ign_theta0 = 0.0;
    int n_col = 0, n_row = 0;
    std::vector<float> lnF;  // n_row x n_col
    // Max over theta' in [IVC, theta_col] of d(r^kappa)/dtheta, r = V_IVC/V (motored pressure-rise
    // rate per unit p_IVC, per deg).
    std::vector<double> motored_rise_cummax;

    struct CrankValues {
        double v, dv, vg;
    };
    CrankValues crank(double theta) const {
        double x = (theta - kCrankLo) / kCrankStep;
        x = clamp(x, 0.0, static_cast<double>(n_crank - 1) - 1e-9);
        const int i = static_cast<int>(x);
        const double w = x - i;
        return {vol[i] + w * (vol[i + 1] - vol[i]), dvol[i] + w * (dvol[i + 1] - dvol[i]),
                volg[i] + w * (volg[i + 1] - volg[i])};
    }
};

namespace {

struct TableKey {
    double bore, stroke, cr, rod, ivc, kappa, gamma, exp_p;
    bool operator==(const TableKey& o) const {
        return bore == o.bore && stroke == o.stroke && cr == o.cr && rod == o.rod && ivc == o.ivc &&
               kappa == o.kappa && gamma == o.gamma && exp_p == o.exp_p;
    }
};

std::shared_ptr<const PlantTables> build_tables(const PlantParams& p) {
    auto t = std::make_shared<PlantTables>();
    const Geometry g(p);
    t->n_crank = static_cast<int>(std::lround(360.0 / PlantTables::kCrankStep)) + 1;
    t->vol.resize(t->n_crank);
    t->dvol.resize(t->n_crank);
    t->volg.resize(t->n_crank);
    for (int i = 0; i < t->n_crank; ++i) {
        const double th = PlantTables::kCrankLo + i * PlantTables::kCrankStep;
        t->vol[i] = g.volume(th);
        t->dvol[i] = g.dvolume(th);
        t->volg[i] = std::pow(t->vol[i], p.gamma_e - 1.0);
    }

    t->ign_theta0 = p.ivc_cad;
    t->n_col = static_cast<int>(std::floor((PlantTables::kIgnEnd - p.ivc_cad) / PlantTables::kIgnStep)) + 1;
    t->n_row = static_cast<int>(std::lround((PlantTables::kBetaHi - PlantTables::kBetaLo) / PlantTables::kBetaStep)) + 1;
    const double v_ivc = g.volume(p.ivc_cad);
    std::vector<double> ln_r(t->n_col), r_exp(t->n_col);
    const double pexp = -p.tau_exp_p * p.kappa_c;  // tau^-1 ~ p^1.05 ~ r^(1.05 kappa)
    t->motored_rise_cummax.resize(t->n_col);
    double cm = 0.0;
    for (int j = 0; j < t->n_col; ++j) {
        const double th = p.ivc_cad + j * PlantTables::kIgnStep;
        const double v = g.volume(th);
        ln_r[j] = std::log(v_ivc / v);
        r_exp[j] = std::exp(pexp * ln_r[j]);
        const double rk = std::exp(p.kappa_c * ln_r[j]);
        const double rise = -p.kappa_c * rk * g.dvolume(th) / v;
        cm = std::max(cm, rise);
        t->motored_rise_cummax[j] = cm;
    }
    t->lnF.resize(static_cast<size_t>(t->n_row) * t->n_col);
    std::vector<double> f(t->n_col);
    for (int i = 0; i < t->n_row; ++i) {
        const double beta = PlantTables::kBetaLo + i * PlantTables::kBetaStep;
        for (int j = 0; j < t->n_col; ++j) {
            const double inv_s = std::exp(-(p.kappa_c - 1.0) * ln_r[j]);  // T_IVC / T_m
            f[j] = r_exp[j] * std::exp(-beta * inv_s);
        }
        double acc = 0.0;
        float* row = &t->lnF[static_cast<size_t>(i) * t->n_col];
        row[0] = -1e30f;
        for (int j = 1; j < t->n_col; ++j) {
            acc += 0.5 * (f[j - 1] + f[j]) * PlantTables::kIgnStep;
            row[j] = static_cast<float>(std::log(std::max(acc, 1e-300)));
        }
    }
    return t;
}

std::shared_ptr<const PlantTables> tables_for(const PlantParams& p) {
    static std::mutex mutex;
    static std::vector<std::pair<TableKey, std::shared_ptr<const PlantTables>>> cache;
    const TableKey key{p.bore_m, p.stroke_m, p.compression_ratio, p.crank_rod_ratio,
                       p.ivc_cad, p.kappa_c,  p.gamma_e,           p.tau_exp_p};
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& e : cache)
        if (e.first == key) return e.second;
    auto t = build_tables(p);
    cache.emplace_back(key, t);
    return t;
}

// Solves ln F(beta, theta) = target for theta. Returns false if F stays below the target up to the
// end of the table.
bool find_soc(const PlantTables& t, double beta, double target, double& theta) {
    double x = (beta - PlantTables::kBetaLo) / PlantTables::kBetaStep;
    x = clamp(x, 0.0, static_cast<double>(t.n_row - 1) - 1e-9);
    const int i = static_cast<int>(x);
    const double w = x - i;
    const float* a = &t.lnF[static_cast<size_t>(i) * t.n_col];
    const float* b = a + t.n_col;
    auto G = [&](int j) { return (1.0 - w) * a[j] + w * b[j]; };
    const int last = t.n_col - 1;
    if (G(last) < target) return false;
    if (G(1) >= target) {
        theta = t.ign_theta0 + PlantTables::kIgnStep;
        return true;
    }
    int lo = 1, hi = last;  // G(lo) < target <= G(hi)
    while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (G(mid) < target)
            lo = mid;
        else
            hi = mid;
    }
    const double glo = G(lo), ghi = G(hi);
    const double frac = (ghi > glo) ? (target - glo) / (ghi - glo) : 0.0;
    theta = t.ign_theta0 + (lo + frac) * PlantTables::kIgnStep;
    return true;
}

// Parabolic refinement of a maximum at interior node j of f.
double refine_max(const double* f, int j, int n) {
    if (j <= 0 || j >= n - 1) return f[j];
    const double den = 2.0 * f[j] - f[j - 1] - f[j + 1];
    if (den <= 0.0) return f[j];
    const double d = f[j + 1] - f[j - 1];
    return f[j] + d * d / (8.0 * den);
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// Random numbers.

double NormalSource::uniform() {
    // 53 random bits, shifted to the open interval (0, 1).
    return (static_cast<double>(engine_() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

double NormalSource::normal() {
    if (has_spare_) {
        has_spare_ = false;
        return spare_;
    }
    const double u1 = uniform();
    const double u2 = uniform();
    const double rad = std::sqrt(-2.0 * std::log(u1));
    const double ang = 2.0 * kPi * u2;
    spare_ = rad * std::sin(ang);
    has_spare_ = true;
    return rad * std::cos(ang);
}

// ------------------------------------------------------------------------------------------------
// Mismatch cases (design note 2.7).

namespace {

struct MismatchCase {
    const char* name;
    const char* description;
    void (*apply)(PlantParams&);
};

const std::array<MismatchCase, 16>& mismatch_cases() {
    static const std::array<MismatchCase, 16> cases = {{
        {"nominal", "parameters of data generation (use a new seed)", [](PlantParams&) {}},
        {"ignition_fast", "A_tau x0.8 (more reactive fuel batch)", [](PlantParams& p) { p.a_tau_ms *= 0.8; }},
        {"ignition_slow", "A_tau x1.25 (less reactive fuel batch)", [](PlantParams& p) { p.a_tau_ms *= 1.25; }},
        {"intake_temp_plus10", "T_int +10 K", [](PlantParams& p) { p.t_int_k += 10.0; }},
        {"intake_temp_minus10", "T_int -10 K", [](PlantParams& p) { p.t_int_k -= 10.0; }},
        {"intake_temp_random_walk", "slow ambient random walk, sigma 0.05 K/cycle, tau 5000 cycles",
         [](PlantParams& p) {
             p.sig_ambient_k = 0.05;
             p.tau_ambient_cycles = 5000.0;
         }},
        {"fuel_injector_plus5", "k_f +5 %", [](PlantParams& p) { p.k_f_mg_per_ms *= 1.05; }},
        {"fuel_injector_minus5", "k_f -5 %", [](PlantParams& p) { p.k_f_mg_per_ms *= 0.95; }},
        {"water_injector_plus10", "k_w +10 %", [](PlantParams& p) { p.k_w_mg_per_ms *= 1.10; }},
        {"water_injector_minus10", "k_w -10 %", [](PlantParams& p) { p.k_w_mg_per_ms *= 0.90; }},
        {"heat_loss_plus", "eps0 +0.03 (more NVO heat loss)", [](PlantParams& p) { p.eps0 += 0.03; }},
        {"heat_loss_minus", "eps0 -0.03 (less NVO heat loss)", [](PlantParams& p) { p.eps0 -= 0.03; }},
        {"wall_tau_half", "tau_w x0.5 (faster wall temperature)", [](PlantParams& p) { p.tau_wall_cycles *= 0.5; }},
        {"wall_tau_double", "tau_w x2 (slower wall temperature)", [](PlantParams& p) { p.tau_wall_cycles *= 2.0; }},
        {"sensor_effects", "NOx sensor lag tau 3 cycles, CA50 measurement sigma 0.5 CAD",
         [](PlantParams& p) {
             p.tau_nox_cycles = 3.0;
             p.sig_ca50_cad = 0.5;
         }},
        {"noise_high", "sigma_T x1.5 (less stable engine)", [](PlantParams& p) { p.sig_t_ivc_k *= 1.5; }},
    }};
    return cases;
}

const MismatchCase& find_case(const std::string& name) {
    for (const auto& c : mismatch_cases())
        if (name == c.name) return c;
    std::ostringstream msg;
    msg << "unknown mismatch case '" << name << "'; valid names: ";
    bool first = true;
    for (const auto& c : mismatch_cases()) {
        msg << (first ? "" : ", ") << c.name;
        first = false;
    }
    throw std::invalid_argument(msg.str());
}

}  // namespace

std::vector<std::string> mismatch_case_names() {
    std::vector<std::string> names;
    for (const auto& c : mismatch_cases()) names.emplace_back(c.name);
    return names;
}

std::string mismatch_case_description(const std::string& name) { return find_case(name).description; }

PlantParams apply_mismatch(const std::string& name, PlantParams base) {
    find_case(name).apply(base);
    return base;
}

// ------------------------------------------------------------------------------------------------
// Plant.

Plant::Plant(const PlantConfig& config) : Plant(config, PlantParams{}) {}

Plant::Plant(const PlantConfig& config, const PlantParams& params)
    : config_(config), params_(apply_mismatch(config.mismatch, params)), rng_(config.seed) {
    tables_ = tables_for(params_);
    const Geometry g(params_);
    v_ivc_ = g.volume(params_.ivc_cad);
    v_evo_ = g.volume(params_.evo_cad);
    v_disp_ = g.v_disp;
    v_clear_ = g.v_clear;
    nox_lag_alpha_ = params_.tau_nox_cycles > 0.0 ? 1.0 - std::exp(-1.0 / params_.tau_nox_cycles) : 1.0;
    ambient_decay_ = params_.tau_ambient_cycles > 0.0 ? 1.0 - 1.0 / params_.tau_ambient_cycles : 0.0;
    reset();
}

void Plant::reset() {
    state_ = initial_state();
    rng_.reseed(config_.seed);
}

CycleOutput Plant::step(const Actuation& u_in) {
    const PlantParams& P = params_;
    const PlantTables& T = *tables_;
    const Geometry geo(P);
    CycleOutput out;

    Actuation u;
    u.doi_fuel_ms = clamp(u_in.doi_fuel_ms, 0.0, 1.5);
    u.doi_water_ms = clamp(u_in.doi_water_ms, 0.0, 1.0);
    u.nvo_cad = clamp(u_in.nvo_cad, 150.0, 360.0);
    out.applied = u;

    // Noise draws, always in the same order (11 per cycle when noise is on).
    double e_t = 0, e_mf = 0, e_mr = 0, e_tau = 0, e_db = 0, e_amb = 0;
    double n_imep = 0, n_ca50 = 0, n_mprr = 0, n_nox_log = 0, n_nox_abs = 0;
    if (config_.noise) {
        e_t = P.sig_t_ivc_k * rng_.normal();
        e_mf = P.sig_m_fuel_rel * rng_.normal();
        e_mr = P.sig_m_res_rel * rng_.normal();
        e_tau = P.sig_tau_log * rng_.normal();
        e_db = P.sig_burn_log * rng_.normal();
        e_amb = P.sig_ambient_k * rng_.normal();
        n_imep = P.sig_imep_bar * rng_.normal();
        n_ca50 = P.sig_ca50_cad * rng_.normal();
        n_mprr = P.sig_mprr_rel * rng_.normal();
        n_nox_log = P.sig_nox_log * rng_.normal();
        n_nox_abs = P.sig_nox_ppm * rng_.normal();
    }

    const PlantState s = state_;
    const double R = P.r_gas;
    const double lhv = P.lhv_j_per_mg * 1e3;  // J/g
    out.t_wall_k = s.t_wall_k;

    // E1 injected masses.
    const double m_f_mg = P.k_f_mg_per_ms * std::max(u.doi_fuel_ms - P.t0_f_ms, 0.0) * (1.0 + e_mf);
    const double m_w_mg = P.k_w_mg_per_ms * std::max(u.doi_water_ms - P.t0_w_ms, 0.0);
    const double m_f = m_f_mg * 1e-3, m_w = m_w_mg * 1e-3;  // g

    // E2 NVO map.
    const double nvo_phys = P.nvo_phys_lo + (u.nvo_cad - 150.0) / 210.0 * (P.nvo_phys_hi - P.nvo_phys_lo);

    // E3 residual trapping.
    const double v_evc = geo.volume(nvo_phys / 2.0);
    const double m_r = P.p_exh_pa * v_evc / (R * s.t_residual_k) * (1.0 + e_mr);

    // E4 NVO recompression: heat loss, then reaction of the carried-over fuel.
    const double eps_nvo = P.eps0 + P.eps1 * (nvo_phys - 120.0) / 100.0;
    const double t_r1 = s.t_wall_k + (s.t_residual_k - s.t_wall_k) * (1.0 - eps_nvo);
    const double m_fu_r = s.y_fuel_unburned * m_r;
    const double eta_rec = P.eta_rec_max / (1.0 + std::exp(-(s.t_residual_k - P.t_rec_k) / P.w_rec_k));
    const double m_o2_r = s.x_o2_residual * (32.0 / kMolarAir) * m_r;
    const double m_rec = std::min(eta_rec * m_fu_r, m_o2_r / kO2MassPerFuel);
    const double t_r2 = t_r1 + m_rec * lhv / (m_r * P.cv_b);
    const double m_fu_carry = m_fu_r - m_rec;

    // E5 isobaric adiabatic intake mixing, then wall pick-up.
    const double pv_r = P.p_int_pa * v_ivc_ / R;  // g K
    const double t_in = P.t_int_k + P.dt_int_k + s.dt_ambient_k;
    const double m_air = std::max((pv_r - m_r * t_r2) / t_in, 0.02);
    double t_mix = pv_r / (m_air + m_r);
    t_mix += P.h_int * (s.t_wall_k - t_mix);

    // E6 evaporative cooling and cyclic temperature noise.
    const double heat_cap = (m_air + m_r) * P.cv_u + (m_f_mg + m_w_mg) * 1.5e-3;
    const double t_ivc = t_mix -
                         (P.eta_ev_fuel * m_f_mg * P.hfg_fuel_j_per_mg + P.eta_ev_water * m_w_mg * P.h_water_j_per_mg) /
                             heat_cap +
                         e_t;
    const double m_cyl = m_air + m_r + m_f + m_w;
    const double p_ivc = m_cyl * R * t_ivc / v_ivc_;

    // E7 composition.
    const double m_fuel = m_f + m_fu_carry;
    const double n_air = m_air / kMolarAir, n_r = m_r / kMolarAir, n_w = m_w / kMolarWater;
    const double n_fuel = m_fuel / kMolarFuel;
    const double n_o2 = 0.21 * n_air + s.x_o2_residual * n_r;
    const double n_tot = n_air + n_r + n_w + n_fuel;
    const double chi_o2 = 100.0 * n_o2 / n_tot;
    const double phi_raw = kO2PerFuel * n_fuel / std::max(n_o2, 1e-12);
    const double phi = clamp(phi_raw, 0.05, 1.2);
    const double x_r = m_r / (m_air + m_r);

    // E9/E10 ignition: integral dtheta / (9 tau) = C * F(beta, theta).
    const double cad_per_ms = 6.0 * P.rpm / 1000.0;
    const double ln_c = -P.tau_exp_p * std::log(p_ivc / kAtm) - P.tau_exp_phi * std::log(phi) -
                        P.tau_exp_o2 * std::log(chi_o2) - std::log(cad_per_ms * P.a_tau_ms) - e_tau;
    const double beta = P.e_over_r_k / std::max(t_ivc, 1.0);
    double soc = 0.0;
    const bool ignited = find_soc(T, beta, -ln_c, soc) && soc <= P.theta_ign_max_cad;

    // E11 burn duration; E10 fallback.
    double burn;
    if (ignited) {
        burn = P.burn_dtheta0_cad * std::exp(P.burn_c_soc * (soc - P.burn_theta_ref_cad)) *
               std::pow(phi / P.burn_phi_ref, -P.burn_c_phi) * (1.0 + P.burn_c_xr * (x_r - P.burn_xr_ref)) *
               std::exp(e_db);
    } else {
        soc = P.sa_soc_cad;
        burn = P.sa_burn_cad * std::exp(e_db);
    }
    burn = clamp(burn, P.burn_min_cad, P.burn_max_cad);

    // E12 CA50: the 50 % point of the Wiebe profile, z^(m+1) = ln 2 / a.
    const double ca50 = soc + std::pow(std::log(2.0) / P.wiebe_a, 1.0 / (P.wiebe_m + 1.0)) * burn;

    // E13 combustion efficiency.
    const double m_burn = std::min(m_fuel, 32.0 * n_o2 / kO2MassPerFuel);
    const double ln_r_soc = std::log(v_ivc_ / geo.volume(soc));
    const double r_soc_km1 = std::exp((P.kappa_c - 1.0) * ln_r_soc);
    const double t_soc = t_ivc * r_soc_km1;
    const double eta_ph = 1.0 / (1.0 + std::exp((ca50 - P.ca50_quench_cad) / P.ca50_quench_width_cad));
    const double eta_pre = ignited ? P.eta_max * eta_ph : (P.spark_assist ? P.sa_eta_factor : 0.0);
    const double t_est = t_soc + eta_pre * m_burn * lhv * (1.0 - P.f_ht) / (m_cyl * P.cv_b);
    const double eta_t = 1.0 / (1.0 + std::exp(-(t_est - P.t_co_k) / P.w_co_k));
    const double eta_c = eta_pre * eta_t;
    const double q = eta_c * m_burn * lhv;  // J

    // E14 pressure trace after SOC: p V^g = K0 + c J(theta), J = integral V^(g-1) dx_b.
    const double g = P.gamma_e;
    const double p_soc = p_ivc * std::exp(P.kappa_c * ln_r_soc);
    const double v_soc = v_ivc_ / std::exp(ln_r_soc);
    const double vg_soc = std::pow(v_soc, g - 1.0);
    const double k0 = p_soc * v_soc * vg_soc;
    const double c_heat = (g - 1.0) * (1.0 - P.f_ht) * q;

    constexpr int kN = 40;
    double z_end = 1.4;
    if (soc + z_end * burn > P.evo_cad) z_end = (P.evo_cad - soc) / burn;
    const double hz = z_end / kN;
    const double htheta = hz * burn;
    const double a = P.wiebe_a, m = P.wiebe_m;
    const bool m_is_2 = (m == 2.0);
    std::array<double, kN + 1> dpdt{}, pv{}, pr{};
    double jint = 0.0, f_prev = 0.0;
    int i_dp = 0, i_pv = 0, i_p = 0;
    double k_end = k0;
    for (int j = 0; j <= kN; ++j) {
        const double z = j * hz;
        const double th = soc + burn * z;
        const PlantTables::CrankValues c = T.crank(th);
        const double zm = m_is_2 ? z * z : std::pow(z, m);
        const double e = std::exp(-a * zm * z);
        const double dxb = a * (m + 1.0) * zm * e / burn;  // per deg
        const double f = c.vg * dxb;
        if (j > 0) jint += 0.5 * (f_prev + f) * htheta;
        f_prev = f;
        const double k = k0 + c_heat * jint;
        const double p = k / (c.v * c.vg);
        pr[j] = p;
        pv[j] = k / c.vg;
        dpdt[j] = c_heat * dxb / c.v - g * p * c.dv / c.v;
        if (dpdt[j] > dpdt[i_dp]) i_dp = j;
        if (pv[j] > pv[i_pv]) i_pv = j;
        if (pr[j] > pr[i_p]) i_p = j;
        k_end = k;
    }
    const double xb_end = 1.0 - std::exp(-a * std::pow(z_end, m + 1.0));
    double mprr = refine_max(dpdt.data(), i_dp, kN + 1);
    double pv_max = refine_max(pv.data(), i_pv, kN + 1);
    double p_max = refine_max(pr.data(), i_p, kN + 1);

    // Motored part before SOC.
    {
        const double xcol = (soc - T.ign_theta0) / PlantTables::kIgnStep;
        const int jc = static_cast<int>(clamp(std::floor(xcol), 0.0, T.n_col - 1.0));
        mprr = std::max(mprr, p_ivc * T.motored_rise_cummax[jc]);
        const double th_m = std::min(soc, 0.0);
        const double ln_r_m = std::log(v_ivc_ / geo.volume(th_m));
        p_max = std::max(p_max, p_ivc * std::exp(P.kappa_c * ln_r_m));
        pv_max = std::max(pv_max, p_ivc * v_ivc_ * std::exp((P.kappa_c - 1.0) * ln_r_m));
    }
    // Compression continuing after a burn that ends before TDC.
    const double theta_end = soc + z_end * burn;
    if (theta_end < 0.0) {
        constexpr int kM = 8;
        for (int j = 1; j <= kM; ++j) {
            const double th = theta_end * (1.0 - static_cast<double>(j) / kM);
            const PlantTables::CrankValues c = T.crank(th);
            const double p = k_end / (c.v * c.vg);
            mprr = std::max(mprr, -g * p * c.dv / c.v);
            p_max = std::max(p_max, p);
            pv_max = std::max(pv_max, k_end / c.vg);
        }
    }

    // E15 load. Work by parts: integral p dV = compression + motored expansion + combustion term.
    const double vg_evo = std::pow(v_evo_, g - 1.0);
    const double w_comp = p_ivc * v_ivc_ * (r_soc_km1 - 1.0) / (1.0 - P.kappa_c);
    const double w_mot = k0 * (1.0 / vg_evo - 1.0 / vg_soc) / (1.0 - g);
    const double w_comb = (1.0 - P.f_ht) * q * (xb_end - jint / vg_evo);
    const double imep_g = (w_comp + w_mot + w_comb) / v_disp_ * 1e-5;
    const double imep = imep_g - (P.pmep0_bar + P.pmep1_bar * (nvo_phys - 120.0) / 100.0);

    // E16 MPRR in bar/CAD.
    mprr *= 1e-5;

    // E17 NOx.
    const double t_max = pv_max / (m_cyl * R);
    const double n_burned = eta_c * m_burn / kMolarFuel;
    const double n_o2_end = std::max(n_o2 - kO2PerFuel * n_burned, 0.0);
    const double x_o2_end = n_o2_end / (n_tot + kMolesGainPerFuel * n_burned);
    const double nox_kin = P.nox_ref_ppm * std::exp(P.e_no_k * (1.0 / P.t_ref_no_k - 1.0 / t_max)) *
                           std::sqrt(x_o2_end / P.x_o2_ref_no);
    const double nox = P.nox_sat_ppm * (1.0 - std::exp(-nox_kin / P.nox_sat_ppm));

    // E18 exhaust state for cycle k+1.
    const double p_evo = k_end / (v_evo_ * vg_evo);
    const double t_evo = p_evo * v_evo_ / (m_cyl * R);
    const double t_bd = t_evo * std::pow(P.p_exh_pa / p_evo, (g - 1.0) / g);
    PlantState ns = s;
    ns.t_residual_k = clamp(s.t_wall_k + (t_bd - s.t_wall_k) * (1.0 - P.eps_ex), s.t_wall_k + P.t_r_min_above_wall_k,
                            P.t_r_max_k);
    ns.y_fuel_unburned = (m_fuel - eta_c * m_burn) / m_cyl;
    ns.x_o2_residual = x_o2_end;

    // E19 slow states.
    ns.t_wall_k = s.t_wall_k + (P.t_wall_base_k + P.t_wall_gain_k_per_bar * imep_g - s.t_wall_k) / P.tau_wall_cycles;
    ns.dt_ambient_k = s.dt_ambient_k * ambient_decay_ + e_amb;

    // E20 measurements.
    ns.nox_sensor_ppm = s.nox_sensor_ppm + nox_lag_alpha_ * (nox - s.nox_sensor_ppm);
    const double nox_seen = P.tau_nox_cycles > 0.0 ? ns.nox_sensor_ppm : nox;
    state_ = ns;

    out.imep_true_bar = imep;
    out.ca50_true_cad = ca50;
    out.nox_true_ppm = nox;
    out.mprr_true_bar_per_cad = mprr;
    out.imep_bar = imep + n_imep;
    out.ca50_cad = ca50 + n_ca50;
    out.mprr_bar_per_cad = std::max(mprr * (1.0 + n_mprr), 0.0);
    out.nox_ppm = std::max(nox_seen * std::exp(n_nox_log) + n_nox_abs, 0.0);
    out.misfire = !ignited;
    out.partial_burn = ignited && eta_c < P.partial_burn_eta * P.eta_max;
    out.imep_gross_bar = imep_g;
    out.soc_cad = soc;
    out.burn_duration_cad = burn;
    out.eta_comb = eta_c;
    out.t_ivc_k = t_ivc;
    out.p_ivc_bar = p_ivc * 1e-5;
    out.t_max_k = t_max;
    out.p_max_bar = p_max * 1e-5;
    out.residual_fraction = x_r;
    out.lambda = 1.0 / std::max(phi_raw, 1e-12);
    out.m_fuel_mg = m_fuel * 1e3;
    out.m_air_mg = m_air * 1e3;
    out.m_residual_mg = m_r * 1e3;
    out.t_exhaust_k = ns.t_residual_k;
    return out;
}

// ------------------------------------------------------------------------------------------------
// Feed-forward map (design note 3.2).

double nvo_feedforward(double doi_fuel_ms, double doi_water_ms) {
    static const double kFuel0 = 0.4, kFuelStep = 0.1;
    static const double kTable[3][12] = {
        {266, 232, 214, 202, 190, 182, 176, 170, 164, 160, 156, 152},
        {272, 250, 226, 212, 200, 192, 184, 178, 172, 168, 162, 156},
        {276, 260, 244, 224, 212, 202, 192, 186, 180, 174, 164, 160},
    };
    const double xf = (doi_fuel_ms - kFuel0) / kFuelStep;  // may lie outside [0, 11]: extrapolate
    const int i = static_cast<int>(clamp(std::floor(xf), 0.0, 10.0));
    const double wf = xf - i;
    const double xw = clamp(doi_water_ms, 0.0, 1.0) / 0.5;
    const int k = std::min(static_cast<int>(xw), 1);
    const double ww = xw - k;
    auto row = [&](int r) { return kTable[r][i] + wf * (kTable[r][i + 1] - kTable[r][i]); };
    return row(k) + ww * (row(k + 1) - row(k));
}

// ------------------------------------------------------------------------------------------------
// Steady state and NVO solver.

namespace {

SteadyState steady_state_from(Plant& plant, const Actuation& u, PlantState s0) {
    SteadyState ss;
    PlantState s = s0;
    constexpr int kOuter = 60, kInner = 80;
    CycleOutput prev, cur;
    for (int outer = 0; outer < kOuter; ++outer) {
        const double t_wall = s.t_wall_k;
        bool inner_ok = false;
        double imep_g_sum = 0.0;
        for (int k = 0; k < kInner; ++k) {
            plant.set_state(s);
            prev = cur;
            cur = plant.step(u);
            ++ss.cycles;
            s = plant.state();
            s.t_wall_k = t_wall;  // wall temperature frozen within the inner loop
            if (k > 0 && std::fabs(cur.ca50_true_cad - prev.ca50_true_cad) < 1e-9 &&
                std::fabs(cur.imep_gross_bar - prev.imep_gross_bar) < 1e-11 &&
                std::fabs(cur.t_exhaust_k - prev.t_exhaust_k) < 1e-8) {
                inner_ok = true;
                break;
            }
        }
        imep_g_sum = inner_ok ? cur.imep_gross_bar : 0.5 * (cur.imep_gross_bar + prev.imep_gross_bar);
        const PlantParams& P = plant.params();
        const double t_wall_target = P.t_wall_base_k + P.t_wall_gain_k_per_bar * imep_g_sum;
        s.t_wall_k = t_wall_target;
        if (std::fabs(t_wall_target - t_wall) < 1e-7) {
            ss.converged = inner_ok;
            break;
        }
    }
    // Report the cycle at the fixed point (the wall update of this cycle is then a no-op).
    plant.set_state(s);
    ss.output = plant.step(u);
    ++ss.cycles;
    ss.state = s;
    plant.set_state(s);
    return ss;
}

}  // namespace

SteadyState steady_state(const Actuation& u, const std::string& mismatch, const PlantParams& base) {
    Plant plant(PlantConfig{0, false, mismatch}, base);
    return steady_state_from(plant, u, Plant::initial_state());
}

NvoSolution nvo_for_ca50(double doi_fuel_ms, double doi_water_ms, double ca50_target_cad, const std::string& mismatch,
                         const PlantParams& base) {
    Plant plant(PlantConfig{0, false, mismatch}, base);
    NvoSolution sol;
    // CA50 of the steady state, continuing from the state of the previous solve (stays on a branch).
    PlantState s = Plant::initial_state();
    auto ca50_at = [&](double nvo, SteadyState* keep) {
        SteadyState st = steady_state_from(plant, Actuation{doi_fuel_ms, doi_water_ms, nvo}, s);
        s = st.state;
        if (keep) *keep = st;
        return st.output.ca50_true_cad;
    };
    constexpr double kStep = 4.0;
    double lo = 150.0;
    double ca_lo = ca50_at(lo, nullptr);
    if (ca_lo <= ca50_target_cad) {
        sol.nvo_cad = lo;
        return sol;  // even the smallest NVO phases earlier than the target
    }
    double hi = lo;
    bool bracket = false;
    PlantState s_lo = s;
    while (hi < 360.0) {
        hi = std::min(hi + kStep, 360.0);
        const double ca = ca50_at(hi, nullptr);
        if (ca <= ca50_target_cad) {
            bracket = true;
            break;
        }
        lo = hi;
        s_lo = s;
    }
    if (!bracket) {
        sol.nvo_cad = 360.0;
        return sol;
    }
    for (int it = 0; it < 30 && hi - lo > 1e-6; ++it) {
        const double mid = 0.5 * (lo + hi);
        s = s_lo;
        const double ca = ca50_at(mid, nullptr);
        if (ca > ca50_target_cad) {
            lo = mid;
            s_lo = s;
        } else {
            hi = mid;
        }
    }
    sol.nvo_cad = 0.5 * (lo + hi);
    s = s_lo;
    ca50_at(sol.nvo_cad, &sol.at_solution);
    // A bracket across a jump (misfire branch to autoignition) is no solution.
    sol.found = std::fabs(sol.at_solution.output.ca50_true_cad - ca50_target_cad) < 0.05;
    return sol;
}

}  // namespace hcci
