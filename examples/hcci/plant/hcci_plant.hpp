// Cycle-to-cycle HCCI engine plant with negative valve overlap (NVO), fuel and water direct injection.
//
// One call of Plant::step() simulates one combustion event k: residual trapping at EVC, NVO
// recompression (heat loss, reaction of carried-over fuel), isobaric intake mixing, evaporative
// cooling, Livengood-Wu autoignition with a He-type ignition delay, a Wiebe burn whose duration grows
// with late phasing, a combustion efficiency that collapses at late phasing and cold peak temperature,
// the single-zone pressure trace (constant ratio of specific heats on each side of the start of
// combustion), IMEP, peak pressure-rise rate, thermal NOx and the exhaust state handed to cycle k+1.
//
// The equations E1-E20 and the parameters are those of the design note
// shared/reference/hcci_plant_model.md (sections 2.3 and 2.4); README.md in this folder lists where
// this implementation departs from the note.
//
// Units at the interface: ms, CAD (crank-angle degrees after firing TDC), bar, ppm, K.
#pragma once

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace hcci {

// Manipulated inputs of one cycle.
struct Actuation {
    double doi_fuel_ms = 0.0;   // duration of fuel injection, 0..1.5 ms
    double doi_water_ms = 0.0;  // duration of water injection, 0..1.0 ms
    double nvo_cad = 0.0;       // negative valve overlap (EVC to IVO), 150..360 CAD
};

// Outputs of one cycle. The first four are what the test bench measures (measurement noise
// included when noise is on); the *_true fields are the same quantities without measurement noise.
struct CycleOutput {
    double imep_bar = 0.0;          // net IMEP, measured
    double ca50_cad = 0.0;          // CA50 [CAD aTDC], measured
    double nox_ppm = 0.0;           // engine-out NOx, measured (after the optional sensor lag)
    double mprr_bar_per_cad = 0.0;  // maximum pressure-rise rate, measured

    double imep_true_bar = 0.0;
    double ca50_true_cad = 0.0;
    double nox_true_ppm = 0.0;
    double mprr_true_bar_per_cad = 0.0;

    bool misfire = false;       // no autoignition before theta_ign_max (spark-assist fallback burn used)
    bool partial_burn = false;  // autoignited, but combustion efficiency below partial_burn_eta

    // Diagnostics of the cycle.
    double imep_gross_bar = 0.0;
    double soc_cad = 0.0;             // start of combustion
    double burn_duration_cad = 0.0;   // Wiebe 0-99 % duration
    double eta_comb = 0.0;            // combustion efficiency eta_c
    double t_ivc_k = 0.0;             // charge temperature at IVC
    double p_ivc_bar = 0.0;
    double t_max_k = 0.0;             // peak bulk temperature
    double p_max_bar = 0.0;           // peak pressure
    double residual_fraction = 0.0;   // x_r = m_r / (m_air + m_r)
    double lambda = 0.0;              // 1/phi (phi before clipping)
    double m_fuel_mg = 0.0;           // injected plus carried-over fuel
    double m_air_mg = 0.0;
    double m_residual_mg = 0.0;
    double t_exhaust_k = 0.0;         // T_r handed to the next cycle (residual temperature at EVC)
    double t_wall_k = 0.0;            // wall temperature used in this cycle
    Actuation applied;                // inputs after clipping to the hardware ranges
};

// Physical states carried from cycle k-1 to cycle k.
struct PlantState {
    double t_residual_k = 750.0;     // residual temperature at EVC
    double y_fuel_unburned = 0.0;    // mass fraction of unburned fuel in the exhaust
    double x_o2_residual = 0.12;     // O2 mole fraction of the exhaust
    double t_wall_k = 425.0;         // slow wall temperature
    double dt_ambient_k = 0.0;       // slow ambient / intake temperature drift
    double nox_sensor_ppm = 0.0;     // state of the optional first-order NOx sensor lag
};

// All model parameters (design note table 2.4). Defaults are the nominal plant used for data
// generation.
struct PlantParams {
    // Engine geometry and operating point.
    double rpm = 1500.0;
    double bore_m = 0.084;
    double stroke_m = 0.090;
    double compression_ratio = 12.0;
    double crank_rod_ratio = 0.30;  // crank radius / connecting-rod length
    double ivc_cad = -155.0;        // effective IVC
    double evo_cad = 140.0;         // effective EVO
    double p_int_pa = 1.00e5;
    double p_exh_pa = 1.05e5;
    double t_int_k = 313.0;
    double dt_int_k = 15.0;  // port heat pick-up

    // Injectors (E1) and NVO map (E2).
    double k_f_mg_per_ms = 11.5;
    double t0_f_ms = 0.05;
    double k_w_mg_per_ms = 10.0;
    double t0_w_ms = 0.05;
    double nvo_phys_lo = 150.0;
    double nvo_phys_hi = 360.0;

    // Thermodynamic properties.
    double lhv_j_per_mg = 42.5;
    double hfg_fuel_j_per_mg = 0.35;
    double h_water_j_per_mg = 2.8;
    double eta_ev_fuel = 0.30;
    double eta_ev_water = 0.25;
    double kappa_c = 1.32;  // polytropic compression exponent
    double gamma_e = 1.28;  // exponent after start of combustion
    double cv_u = 0.80;     // J/(g K), unburned
    double cv_b = 1.00;     // J/(g K), burned
    double r_gas = 0.287;   // J/(g K)

    // Heat losses and recompression reaction (E4, E5, E18).
    double eps_ex = 0.20;
    double eps0 = 0.12;
    double eps1 = 0.10;
    double h_int = 0.06;
    double eta_rec_max = 0.12;
    double t_rec_k = 650.0;
    double w_rec_k = 40.0;

    // Ignition (E9, E10).
    double a_tau_ms = 1.46e-2;
    double e_over_r_k = 12000.0;
    double tau_exp_p = -1.05;
    double tau_exp_phi = -0.77;
    double tau_exp_o2 = -1.41;
    double theta_ign_max_cad = 20.0;
    bool spark_assist = true;
    double sa_soc_cad = 2.0;
    double sa_burn_cad = 40.0;
    double sa_eta_factor = 0.6;

    // Burn (E11, E12).
    double wiebe_a = 5.0;
    double wiebe_m = 2.0;
    double burn_dtheta0_cad = 12.0;
    double burn_theta_ref_cad = -5.0;
    double burn_c_soc = 0.055;
    double burn_c_phi = 0.5;
    double burn_phi_ref = 0.40;
    double burn_c_xr = 0.8;
    double burn_xr_ref = 0.40;
    double burn_min_cad = 3.0;
    double burn_max_cad = 60.0;
    // CA50 = SOC + (ln 2 / a)^(1/(m+1)) * burn duration: the exact 50 % point of the Wiebe profile
    // x_b = 1 - exp(-a z^(m+1)) (design E12; 0.517549 for a = 5, m = 2). Computed from wiebe_a and
    // wiebe_m, so that CA50 and the pressure trace always use the same profile.

    // Combustion efficiency (E13).
    double eta_max = 0.97;
    double ca50_quench_cad = 21.0;
    double ca50_quench_width_cad = 2.5;
    double t_co_k = 1400.0;
    double w_co_k = 70.0;
    double f_ht = 0.15;
    double partial_burn_eta = 0.80;  // eta_c / eta_max below this marks a partial burn (flag only)

    // Pumping (E15).
    double pmep0_bar = 0.10;
    double pmep1_bar = 0.10;  // per 100 CAD of NVO above 120

    // NOx (E17).
    double e_no_k = 69090.0;
    double t_ref_no_k = 2150.0;
    double nox_ref_ppm = 100.0;
    double nox_sat_ppm = 3000.0;
    double x_o2_ref_no = 0.10;

    // Exhaust and slow states (E18, E19).
    double t_r_max_k = 1400.0;
    double t_r_min_above_wall_k = 30.0;
    double tau_wall_cycles = 300.0;
    double t_wall_base_k = 380.0;
    double t_wall_gain_k_per_bar = 15.0;
    double tau_ambient_cycles = 0.0;  // 0: no ambient drift
    double sig_ambient_k = 0.0;

    // Noise (E20). Process noise: standard deviations per cycle.
    double sig_t_ivc_k = 1.6;
    double sig_m_fuel_rel = 0.01;
    double sig_m_res_rel = 0.008;
    double sig_tau_log = 0.02;
    double sig_burn_log = 0.08;
    // Measurement noise.
    double sig_imep_bar = 0.02;
    double sig_ca50_cad = 0.2;
    double sig_mprr_rel = 0.10;
    double sig_nox_log = 0.05;
    double sig_nox_ppm = 2.0;
    double tau_nox_cycles = 0.0;  // 0: cycle-resolved NOx
};

// Names of the plant-model mismatch cases (design note section 2.7), "nominal" first.
std::vector<std::string> mismatch_case_names();
// One-line description of a case; throws std::invalid_argument for an unknown name.
std::string mismatch_case_description(const std::string& name);
// Returns `base` modified by the named case. Unknown name: std::invalid_argument whose message is
// "unknown mismatch case 'NAME'; valid names: nominal, ...".
PlantParams apply_mismatch(const std::string& name, PlantParams base = PlantParams{});

struct PlantConfig {
    std::uint64_t seed = 0;
    bool noise = true;                 // false: no process and no measurement noise
    std::string mismatch = "nominal";  // see mismatch_case_names()
};

// Seeded Gaussian source: std::mt19937_64 and an own Box-Muller transform, so a seed gives the same
// sequence with every standard library.
class NormalSource {
public:
    explicit NormalSource(std::uint64_t seed) : engine_(seed) {}
    double uniform();   // in (0, 1)
    double normal();    // N(0, 1)
    void reseed(std::uint64_t seed) {
        engine_.seed(seed);
        has_spare_ = false;
    }

private:
    std::mt19937_64 engine_;
    bool has_spare_ = false;
    double spare_ = 0.0;
};

struct PlantTables;  // precomputed crank-angle tables (shared between plants with equal geometry)

class Plant {
public:
    explicit Plant(const PlantConfig& config = PlantConfig{});
    // Custom parameters; config.mismatch is applied on top of `params`.
    Plant(const PlantConfig& config, const PlantParams& params);

    CycleOutput step(const Actuation& u);

    // Back to the initial state and the initial noise stream of the seed.
    void reset();
    const PlantState& state() const { return state_; }
    void set_state(const PlantState& s) { state_ = s; }
    const PlantParams& params() const { return params_; }
    const PlantConfig& config() const { return config_; }
    static PlantState initial_state() { return PlantState{}; }

private:
    PlantConfig config_;
    PlantParams params_;
    PlantState state_;
    NormalSource rng_;
    std::shared_ptr<const PlantTables> tables_;
    // Derived constants.
    double v_ivc_ = 0.0, v_evo_ = 0.0, v_disp_ = 0.0, v_clear_ = 0.0;
    double nox_lag_alpha_ = 1.0;
    double ambient_decay_ = 1.0;
};

// Feed-forward NVO [CAD] for CA50 ~ 6 CAD aTDC (design note section 3.2 table), bilinear in
// (DOI_fuel, DOI_water); linear extrapolation in DOI_fuel outside 0.4..1.5 ms, DOI_water clamped to
// 0..1 ms.
double nvo_feedforward(double doi_fuel_ms, double doi_water_ms);

// Noise-free steady state of the plant at constant inputs (wall temperature included).
struct SteadyState {
    CycleOutput output;
    PlantState state;
    bool converged = false;  // false: the cycle map did not settle (e.g. period-2 near misfire)
    int cycles = 0;          // cycles simulated
};
SteadyState steady_state(const Actuation& u, const std::string& mismatch = "nominal",
                         const PlantParams& base = PlantParams{});

// NVO that gives the requested noise-free steady-state CA50 on the lean autoignition branch, found
// by a scan upward from 150 CAD in 4 CAD steps (each steady state continuing from the previous one)
// and bisection. found == false if no NVO in [150, 360] gives the target (within 0.05 CAD).
struct NvoSolution {
    double nvo_cad = 0.0;
    bool found = false;
    SteadyState at_solution;
};
NvoSolution nvo_for_ca50(double doi_fuel_ms, double doi_water_ms, double ca50_target_cad = 6.0,
                         const std::string& mismatch = "nominal", const PlantParams& base = PlantParams{});

}  // namespace hcci
