// Closed loop of the generated HCCI NMPC and the plant simulator; see closed_loop_core.hpp.
#include "closed_loop_core.hpp"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>

namespace hcci_cl {

using nlohmann::json;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double now_us() {
    // CLOCK_MONOTONIC: immune to wall-clock adjustments during a run
    timespec t{};
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e6 * static_cast<double>(t.tv_sec) + 1e-3 * static_cast<double>(t.tv_nsec);
}

std::array<double, HCCI_NY> measured(const hcci::CycleOutput& o) {
    std::array<double, HCCI_NY> y{};
    y[HCCI_Y_IMEP] = o.imep_bar;
    y[HCCI_Y_CA50] = o.ca50_cad;
    y[HCCI_Y_NOX] = o.nox_ppm;
    y[HCCI_Y_MPRR] = o.mprr_bar_per_cad;
    return y;
}

std::array<double, HCCI_NY> true_outputs(const hcci::CycleOutput& o) {
    std::array<double, HCCI_NY> y{};
    y[HCCI_Y_IMEP] = o.imep_true_bar;
    y[HCCI_Y_CA50] = o.ca50_true_cad;
    y[HCCI_Y_NOX] = o.nox_true_ppm;
    y[HCCI_Y_MPRR] = o.mprr_true_bar_per_cad;
    return y;
}

hcci::Actuation actuation(const std::array<double, HCCI_NU>& u) {
    hcci::Actuation a;
    a.doi_fuel_ms = u[HCCI_U_DOI_FUEL];
    a.doi_water_ms = u[HCCI_U_DOI_WATER];
    a.nvo_cad = u[HCCI_U_NVO];
    return a;
}

std::string read_file(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw std::runtime_error("cannot read '" + path + "'");
    std::ostringstream ss;
    ss << f.rdbuf();
    return ss.str();
}

double rel_diff(double a, double b) { return std::fabs(a - b) / std::max(1.0, std::fabs(b)); }

double mean_of(const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / static_cast<double>(v.size());
}

// p-quantile by the nearest-rank method (p99 of 650 values is the 644th smallest)
double quantile(std::vector<double> v, double p) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    size_t rank = static_cast<size_t>(std::ceil(p * static_cast<double>(v.size())));
    rank = std::min(std::max<size_t>(rank, 1), v.size());
    return v[rank - 1];
}

double max_of(const std::vector<double>& v) { return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()); }

std::string fmt(const char* f, double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, f, x);
    return buf;
}

}  // namespace

// ---------------------------------------------------------------- experiment

const std::vector<double>& imep_levels() {
    // Steps up and down across the band, large (3 bar) and small (0.5 bar) ones, never below 2 bar
    // (the plant cannot hold CA50 = 6 much below 1.7 bar) nor above 5 bar (NOx reaches 300 ppm at
    // ~5.3 bar with CA50 = 6): both ends of the paper's 1-6 bar range leave room for the constraints.
    static const std::vector<double> levels = {2.0, 3.5, 2.5, 4.5, 3.0, 5.0, 2.0, 4.0, 3.0, 5.0, 2.5, 4.0, 3.0};
    return levels;
}

double imep_reference(int cycle) {
    const auto& l = imep_levels();
    const int n = static_cast<int>(l.size());
    const int seg = cycle < 0 ? 0 : (cycle / kSegmentCycles) % n;
    return l[static_cast<size_t>(seg)];
}

const std::array<OutputConstraint, HCCI_NY>& output_constraints() {
    static const std::array<OutputConstraint, HCCI_NY> c = {{
        {"imep", "bar", HCCI_Y_IMEP, 1.0, 6.0},
        {"ca50", "CAD aTDC", HCCI_Y_CA50, 0.0, 17.0},
        {"nox", "ppm", HCCI_Y_NOX, -kInf, 300.0},  // the experiment's limit (Table 2 says 500)
        {"mprr", "bar/CAD", HCCI_Y_MPRR, -kInf, 15.0},
    }};
    return c;
}

// ---------------------------------------------------------------- spec

namespace {

// FNV-1a 64 of bytes, as 16 hex digits
std::string fnv1a64_hex(const std::string& bytes) {
    unsigned long long h = 1469598103934665603ULL;
    for (unsigned char c : bytes) {
        h ^= c;
        h *= 1099511628211ULL;
    }
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", h);
    return buf;
}

}  // namespace

std::string spec_hash_of_text(const std::string& text) {
    // The generator's hash (generator/spec_parse.cpp): FNV-1a 64 over nlohmann's dump(), which is
    // canonical because nlohmann's objects keep keys sorted.
    return fnv1a64_hex(json::parse(text).dump());
}

namespace {
void hash_walk(const json& v, std::string& out) {
    if (v.is_object()) {  // nlohmann keeps keys sorted
        out += 'o';
        for (const auto& [k, e] : v.items()) {
            out += 'k';
            out += k;
            out += '\0';
            hash_walk(e, out);
        }
        out += '}';
    } else if (v.is_array()) {
        out += 'a';
        for (const json& e : v) hash_walk(e, out);
        out += ']';
    } else if (v.is_boolean()) {
        out += v.get<bool>() ? 't' : 'f';
    } else if (v.is_number()) {
        const double d = v.get<double>();
        unsigned char b[8];
        std::uint64_t bits;
        std::memcpy(&bits, &d, 8);
        for (int i = 0; i < 8; ++i) b[i] = static_cast<unsigned char>(bits >> (8 * i));  // little endian
        out += 'n';
        out.append(reinterpret_cast<const char*>(b), 8);
    } else if (v.is_string()) {
        out += 's';
        out += v.get<std::string>();
        out += '\0';
    } else {
        out += 'z';
    }
}
}  // namespace

std::string network_hash(const json& spec) {
    json part = json::object();
    for (const char* k : {"inputs", "outputs", "network", "test_vectors"})
        if (spec.contains(k)) part[k] = spec[k];
    std::string bytes;
    hash_walk(part, bytes);
    return fnv1a64_hex(bytes);
}

SpecInfo load_spec_info(const std::string& path) {
    SpecInfo info;
    info.path = path;
    const std::string text = read_file(path);
    json j;
    try {
        j = json::parse(text);
        info.hash = spec_hash_of_text(text);
        info.network_hash = network_hash(j);
    } catch (const json::exception& e) {
        throw std::runtime_error("'" + path + "' is not valid JSON: " + e.what());
    }
    // The solver is compiled from one spec; a different file here would describe another network.
    if (info.hash != HCCI_SPEC_HASH)
        throw std::runtime_error("'" + path + "' (spec hash " + info.hash +
                                 ") is not the spec the linked solver was generated from (spec hash " +
                                 HCCI_SPEC_HASH +
                                 "); configure with -DHCCI_CLOSED_LOOP_SPEC=<that file> and rebuild");
    try {
        info.description = j.value("description", std::string());
        info.trained = info.description.find("UNTRAINED") == std::string::npos;
        const json& ins = j.at("inputs");
        const json& outs = j.at("outputs");
        if (ins.size() != HCCI_NU || outs.size() != HCCI_NY)
            throw std::runtime_error("input/output counts differ from the generated solver");
        for (int k = 0; k < HCCI_NU; ++k) {
            const json& in = ins[static_cast<size_t>(k)];
            info.input_names[k] = in.at("name").get<std::string>();
            // hardware bounds: the mpc section's lower/upper, else the input's range
            double lo = in.at("range")[0].get<double>(), hi = in.at("range")[1].get<double>();
            if (j.contains("mpc") && j["mpc"].contains("inputs"))
                for (const json& mi : j["mpc"]["inputs"])
                    if (mi.value("signal", std::string()) == info.input_names[k]) {
                        lo = mi.value("lower", lo);
                        hi = mi.value("upper", hi);
                    }
            info.u_lower[k] = lo;
            info.u_upper[k] = hi;
        }
        for (int k = 0; k < HCCI_NY; ++k) info.output_names[k] = outs[static_cast<size_t>(k)].at("name").get<std::string>();
        // state order of the generated model: layer by layer, c before h
        std::vector<int> lstm_units;
        for (const json& l : j.at("network").at("layers"))
            if (l.value("type", std::string()) == "lstm") lstm_units.push_back(l.at("units").get<int>());
        for (size_t L = 0; L < lstm_units.size(); ++L) {
            const std::string pre = lstm_units.size() > 1 ? "l" + std::to_string(L) + "_" : "";
            for (const char* kind : {"c", "h"})
                for (int i = 0; i < lstm_units[L]; ++i) info.state_names.push_back(pre + kind + std::to_string(i));
        }
        if (static_cast<int>(info.state_names.size()) != HCCI_NX)
            throw std::runtime_error("LSTM state count differs from the generated solver");
    } catch (const json::exception& e) {
        throw std::runtime_error("'" + path + "' is not a complete nmpcgen spec: " + e.what());
    } catch (const std::runtime_error& e) {
        throw std::runtime_error("'" + path + "': " + e.what());
    }
    return info;
}

// ---------------------------------------------------------------- run

const char* status_name(int status) {
    switch (status) {
    case HCCI_SUCCESS: return "SUCCESS";
    case HCCI_NAN_DETECTED: return "NAN_DETECTED";
    case HCCI_MAXITER: return "MAXITER";
    case HCCI_MINSTEP: return "MINSTEP";
    case HCCI_QP_FAILURE: return "QP_FAILURE";
    case HCCI_READY: return "READY";
    case HCCI_INFEASIBLE: return "INFEASIBLE";
    default: return "UNKNOWN";
    }
}

bool status_is_valid(int status) {
    // READY is prepare()'s answer, never the result of a solve or a feedback
    return status == HCCI_SUCCESS || status == HCCI_NAN_DETECTED || status == HCCI_MAXITER ||
           status == HCCI_MINSTEP || status == HCCI_QP_FAILURE || status == HCCI_INFEASIBLE;
}

namespace {

// References of the solve at cycle k: IMEP from the profile, CA50 6 CAD, the other outputs keep the
// spec's reference (NOx: 0, "minimised"). Without preview every stage gets cycle k's reference, as in
// the experiment, where the engine controller sends only the current target.
void set_references(hcci_solver& s, const std::array<double, HCCI_NY>& spec_ref, int k, bool preview) {
    for (int i = 0; i <= HCCI_N; ++i) {
        std::array<double, HCCI_NY> ref = spec_ref;
        ref[HCCI_Y_IMEP] = imep_reference(preview ? k + i : k);
        ref[HCCI_Y_CA50] = kCa50ReferenceCad;
        hcci_solver_set_reference(&s, i, ref.data());
    }
}

void check_hard_bounds(const SpecInfo& spec, const std::array<double, HCCI_NU>& u, int k) {
    for (int j = 0; j < HCCI_NU; ++j)
        if (!(std::isfinite(u[j]) && u[j] >= spec.u_lower[j] && u[j] <= spec.u_upper[j])) {
            std::ostringstream m;
            m << "cycle " << k << ": control " << spec.input_names[j] << " = " << u[j] << " outside its hard bounds ["
              << spec.u_lower[j] << ", " << spec.u_upper[j] << "]";
            throw HardBoundViolation(m.str());
        }
}

}  // namespace

Result run_closed_loop(const Config& config, const SpecInfo& spec) {
    if (config.cycles < 1) throw std::invalid_argument("cycles must be at least 1");
    if (config.warmup_cycles < 1) throw std::invalid_argument("warm-up must be at least 1 cycle (the observer needs a measurement)");
    Result res;
    res.config = config;
    res.spec = spec;
    res.cycles.reserve(static_cast<size_t>(config.cycles));

    // Plant: the mismatch case on top of the nominal parameters (throws for an unknown name). It starts
    // from the noise-free steady state at the warm-up inputs, i.e. an engine already warm at that point:
    // the wall temperature settles with a 300-cycle time constant and would otherwise drift through the
    // whole experiment.
    hcci::Plant plant(hcci::PlantConfig{config.seed, config.noise, config.mismatch});
    const std::array<double, HCCI_NU> u_warm = kWarmupInputs;
    plant.set_state(hcci::steady_state(actuation(u_warm), config.mismatch).state);

    // Warm-up: fixed inputs, the observer runs from x = 0 so its LSTM state forgets the arbitrary start
    // before the controller relies on it. This is what hcci_model_warmup() does over a stored window:
    // the first cycle's own measurement stands in for the (missing) previous one.
    hcci_model obs;
    hcci_model_init(&obs);
    for (int w = 0; w < config.warmup_cycles; ++w) {
        const hcci::CycleOutput o = plant.step(actuation(u_warm));
        const auto y = measured(o);
        if (w == 0) std::copy(y.begin(), y.end(), obs.y_prev);
        hcci_model_observe(&obs, u_warm.data(), y.data(), nullptr);
        res.warmup_misfires += o.misfire || o.partial_burn;
    }

    // The solver struct is a few tens of kB: on the heap, not on the stack.
    auto solver = std::make_unique<hcci_solver>();
    hcci_solver& s = *solver;
    hcci_solver_init(&s);
    s.opt.rti = config.mode == Mode::rti ? 1 : 0;
    if (config.rti_input_step_limit >= 0) s.opt.rti_input_step_limit = static_cast<hcci_real>(config.rti_input_step_limit);
    if (config.rti_preparation_iterations >= 0) s.opt.rti_preparation_iterations = config.rti_preparation_iterations;
    if (!config.disturbance)
        for (int o = 0; o < HCCI_NY; ++o) s.dist_gain[o] = 0;
    for (int j = 0; j < HCCI_NU; ++j)
        if (s.g_lower[j] != spec.u_lower[j] || s.g_upper[j] != spec.u_upper[j])
            throw std::runtime_error("the solver's input bounds differ from the spec's (" + spec.input_names[j] + ")");
    std::array<double, HCCI_NY> spec_ref{};
    std::copy(s.y_ref[0], s.y_ref[0] + HCCI_NY, spec_ref.begin());

    std::array<double, HCCI_NU> u_prev = u_warm;
    double prepare_us = 0;  // RTI: time of the prepare() done for the coming cycle
    for (int k = 0; k < config.cycles; ++k) {
        CycleRecord r;
        r.cycle = k;
        r.imep_ref = imep_reference(k);
        r.ca50_ref = kCa50ReferenceCad;
        std::copy(obs.x, obs.x + HCCI_NX, r.x0.begin());
        std::copy(obs.y_prev, obs.y_prev + HCCI_NY, r.y_prev.begin());
        r.u_prev = u_prev;

        // z0 = (x(k), y(k-1), u(k-1)): the observer's state, the last measurement, the last input
        hcci_solver_set_initial_state(&s, obs.x, obs.y_prev, u_prev.data());
        std::copy(s.y_dist, s.y_dist + HCCI_NY, r.y_dist.begin());
        if (config.mode == Mode::sqp) {
            set_references(s, spec_ref, k, config.preview);
            const double t0 = now_us();
            r.status = hcci_solver_solve(&s);
            r.solve_us = r.feedback_us = now_us() - t0;
        } else {
            if (k == 0) {  // no previous cycle prepared this one; prepare() needs z0 when there is no plan
                set_references(s, spec_ref, k, config.preview);
                const double t0 = now_us();
                hcci_solver_prepare(&s);
                prepare_us = now_us() - t0;
            }
            const double t0 = now_us();
            r.status = hcci_solver_feedback(&s);
            r.feedback_us = now_us() - t0;
            r.solve_us = prepare_us + r.feedback_us;
        }
        const hcci_stats* st = hcci_solver_get_stats(&s);
        r.sqp_iterations = st->sqp_iterations;
        r.qp_iterations = st->qp_iterations;
        r.qp_iterations_max = st->qp_iterations_max;

        hcci_solver_get_control(&s, r.u.data());
        check_hard_bounds(spec, r.u, k);
        {
            hcci_real pu[HCCI_N][HCCI_NU], py[HCCI_N][HCCI_NY], px[HCCI_N + 1][HCCI_NX];
            hcci_solver_get_plan(&s, pu, py, px);
            for (int i = 0; i < HCCI_N; ++i) {
                std::copy(pu[i], pu[i] + HCCI_NU, r.plan_u[i].begin());
                std::copy(py[i], py[i] + HCCI_NY, r.plan_y[i].begin());
            }
            for (int i = 0; i <= HCCI_N; ++i) std::copy(px[i], px[i] + HCCI_NX, r.plan_x[i].begin());
            r.y_pred = r.plan_y[0];
        }

        // the engine runs cycle k with u(k)
        const hcci::CycleOutput o = plant.step(actuation(r.u));
        r.y_meas = measured(o);
        r.y_true = true_outputs(o);
        r.misfire = o.misfire || o.partial_burn;

        // RTI: shift and linearise for cycle k+1 while "waiting" for its measurement
        if (config.mode == Mode::rti && k + 1 < config.cycles) {
            set_references(s, spec_ref, k + 1, config.preview);
            const double t0 = now_us();
            hcci_solver_prepare(&s);
            prepare_us = now_us() - t0;
        }

        // observer: x(k+1) from x(k), u(k) and y(k-1); then y(k) is stored for the next network input
        hcci_model_observe(&obs, r.u.data(), r.y_meas.data(), r.y_obs_pred.data());
        u_prev = r.u;
        res.cycles.push_back(r);
    }
    return res;
}

void simulate_plan(const CycleRecord& r, std::array<std::array<double, HCCI_NY>, HCCI_N>& y,
                   std::array<std::array<double, HCCI_NX>, HCCI_N + 1>& x) {
    // z_{i+1} = [x+; y_i[fb]; u_i]: the fed-back outputs of stage i are the prediction of stage i-1,
    // of stage 0 the measurement in z0.
    std::array<double, HCCI_NY> y_prev = r.y_prev;
    x[0] = r.x0;
    for (int i = 0; i < HCCI_N; ++i) {
        hcci_real v[HCCI_NV];
        hcci_model_network_input(r.plan_u[i].data(), y_prev.data(), v);
        hcci_model_step(x[i].data(), v, x[i + 1].data(), y[i].data());
        y_prev = y[i];  // the network is fed its own outputs; the estimate only shifts the prediction
        for (int o = 0; o < HCCI_NY; ++o) y[i][o] += r.y_dist[o];
    }
}

double plan_consistency_max_rel(const Result& res) {
    double worst = 0;
    for (const CycleRecord& r : res.cycles) {
        std::array<std::array<double, HCCI_NY>, HCCI_N> y{};
        std::array<std::array<double, HCCI_NX>, HCCI_N + 1> x{};
        simulate_plan(r, y, x);
        for (int i = 0; i < HCCI_N; ++i)
            for (int o = 0; o < HCCI_NY; ++o) worst = std::max(worst, rel_diff(r.plan_y[i][o], y[i][o]));
        for (int i = 0; i <= HCCI_N; ++i)
            for (int a = 0; a < HCCI_NX; ++a) worst = std::max(worst, rel_diff(r.plan_x[i][a], x[i][a]));
    }
    return worst;
}

// ---------------------------------------------------------------- results

json load_training_report(const std::string& path) {
    if (path.empty() || !std::filesystem::exists(path)) return nullptr;
    try {
        return json::parse(read_file(path));
    } catch (const json::exception& e) {
        throw std::runtime_error("training report '" + path + "' is not valid JSON: " + e.what());
    }
}

namespace {

json violation_entry(const Result& res, const OutputConstraint& c) {
    int count = 0, count_true = 0, worst_cycle = -1;
    double worst = 0, worst_excess = -kInf;
    for (const CycleRecord& r : res.cycles) {
        const double y = r.y_meas[c.index], yt = r.y_true[c.index];
        // excess beyond the nearer violated side; negative (the margin) when inside
        const double excess = std::max(c.lower - y, y - c.upper);
        if (excess > 0) ++count;
        if (std::max(c.lower - yt, yt - c.upper) > 0) ++count_true;
        if (excess > worst_excess) {
            worst_excess = excess;
            worst = y;
            worst_cycle = r.cycle;
        }
    }
    json e = {{"unit", c.unit}, {"count", count}, {"count_true_outputs", count_true}, {"worst", worst},
              {"worst_cycle", worst_cycle}};
    e["lower"] = std::isfinite(c.lower) ? json(c.lower) : json(nullptr);
    e["upper"] = std::isfinite(c.upper) ? json(c.upper) : json(nullptr);
    return e;
}

json model_accuracy(const json& report, const std::string& network_hash) {
    if (report.is_null() || !report.contains("table1")) return nullptr;
    json out = json::object();
    for (const auto& [name, entry] : report["table1"].items()) {
        json e = json::object();
        for (const char* part : {"training", "validation"})
            if (entry.contains(part) && entry[part].contains("rmse")) e[part + std::string("_rmse")] = entry[part]["rmse"];
        if (entry.contains("unit")) e["unit"] = entry["unit"];
        out[name] = e;
    }
    // train.py records the hash of the spec's network part (network_hash.py): tells whether the report
    // belongs to the network in use, whatever the spec's mpc section says since; unknown without it
    json result = {{"table1", out}, {"for_this_spec", nullptr}};
    if (report.contains("network_hash") && report["network_hash"].is_string())
        result["for_this_spec"] = report["network_hash"].get<std::string>() == network_hash;
    return result;
}

}  // namespace

json summarize(const Result& res, const json& training_report) {
    const auto& cyc = res.cycles;
    const double n = static_cast<double>(cyc.size());
    double se_imep = 0, se_ca50 = 0, fuel = 0, water = 0;
    std::array<double, HCCI_NY> se_model{};
    std::vector<double> t_solve, t_fb, sqp, qp;
    std::map<std::string, int> status_counts;
    int misfires = 0, max_sqp = 0, max_qp = 0, max_qp_one = 0;
    double obs_vs_plan = 0;
    for (const CycleRecord& r : cyc) {
        se_imep += std::pow(r.y_meas[HCCI_Y_IMEP] - r.imep_ref, 2);
        se_ca50 += std::pow(r.y_meas[HCCI_Y_CA50] - r.ca50_ref, 2);
        for (int o = 0; o < HCCI_NY; ++o) {
            se_model[o] += std::pow(r.y_obs_pred[o] - r.y_meas[o], 2);
            obs_vs_plan = std::max(obs_vs_plan, rel_diff(r.y_pred[o] - r.y_dist[o], r.y_obs_pred[o]));
        }
        fuel += r.u[HCCI_U_DOI_FUEL];
        water += r.u[HCCI_U_DOI_WATER];
        t_solve.push_back(r.solve_us);
        t_fb.push_back(r.feedback_us);
        sqp.push_back(r.sqp_iterations);
        qp.push_back(r.qp_iterations);
        max_sqp = std::max(max_sqp, r.sqp_iterations);
        max_qp = std::max(max_qp, r.qp_iterations);
        max_qp_one = std::max(max_qp_one, r.qp_iterations_max);
        ++status_counts[std::string(status_name(r.status)) + (status_is_valid(r.status) ? "" : "_" + std::to_string(r.status))];
        misfires += r.misfire;
    }
    json s;
    s["spec"] = {{"path", res.spec.path}, {"hash", res.spec.hash}, {"description", res.spec.description},
                 {"trained", res.spec.trained}};
    const Config& c = res.config;
    s["config"] = {{"cycles", c.cycles},
                   {"warmup_cycles", c.warmup_cycles},
                   {"warmup_inputs", {{"doi_fuel_ms", kWarmupInputs[0]}, {"doi_water_ms", kWarmupInputs[1]}, {"nvo_cad", kWarmupInputs[2]}}},
                   {"seed", c.seed},
                   {"noise", c.noise},
                   {"mismatch", c.mismatch},
                   {"mismatch_description", hcci::mismatch_case_description(c.mismatch)},
                   {"mode", c.mode == Mode::sqp ? "sqp" : "rti"},
                   {"rti_input_step_limit", c.rti_input_step_limit >= 0 ? nlohmann::json(c.rti_input_step_limit) : nlohmann::json("spec")},
                   {"rti_preparation_iterations", c.rti_preparation_iterations >= 0 ? nlohmann::json(c.rti_preparation_iterations) : nlohmann::json("spec")},
                   {"preview", c.preview},
                   {"disturbance", c.disturbance},
                   {"horizon", HCCI_N},
                   {"max_sqp_iterations", PaperFigures::sqp_iterations},
                   {"reference", {{"imep_levels_bar", imep_levels()}, {"segment_cycles", kSegmentCycles}, {"ca50_cad", kCa50ReferenceCad}}}};
    s["cycles"] = cyc.size();
    s["imep_rmse_bar"] = std::sqrt(se_imep / n);
    s["ca50_rmse_cad"] = std::sqrt(se_ca50 / n);

    json viol = json::object();
    int total = 0;
    for (const auto& oc : output_constraints()) {
        viol[oc.name] = violation_entry(res, oc);
        total += viol[oc.name]["count"].get<int>();
    }
    s["violations"] = viol;
    s["violations_total"] = total;  // summed over outputs (a cycle can count twice)
    // hard bounds are asserted in the loop: a run that got here never left them
    json hard = json::object();
    for (int j = 0; j < HCCI_NU; ++j)
        hard[res.spec.input_names[j]] = {{"lower", res.spec.u_lower[j]}, {"upper", res.spec.u_upper[j]}, {"count", 0}};
    s["hard_bound_violations"] = hard;

    s["solve_time_us"] = {{"mean", mean_of(t_solve)}, {"p99", quantile(t_solve, 0.99)}, {"max", max_of(t_solve)}};
    s["feedback_time_us"] = {{"mean", mean_of(t_fb)}, {"p99", quantile(t_fb, 0.99)}, {"max", max_of(t_fb)}};
    s["sqp_iterations"] = {{"mean", mean_of(sqp)}, {"max", max_sqp}};
    s["qp_iterations"] = {{"mean", mean_of(qp)}, {"max", max_qp}, {"max_one_qp", max_qp_one}};
    s["fuel_used_ms"] = fuel;
    s["water_used_ms"] = water;
    s["model_one_step_rmse"] = {{"imep_bar", std::sqrt(se_model[HCCI_Y_IMEP] / n)},
                                {"ca50_cad", std::sqrt(se_model[HCCI_Y_CA50] / n)},
                                {"nox_ppm", std::sqrt(se_model[HCCI_Y_NOX] / n)},
                                {"mprr_bar_per_cad", std::sqrt(se_model[HCCI_Y_MPRR] / n)}};
    s["status_counts"] = status_counts;
    s["plan_consistency_max_rel"] = plan_consistency_max_rel(res);
    s["observer_vs_plan_max_rel"] = obs_vs_plan;
    s["misfire_cycles"] = misfires;
    s["warmup_misfire_cycles"] = res.warmup_misfires;
    // the paper's tracking figures, and no NOx cycle above the experiment's limit (the paper had one)
    const bool met = s["imep_rmse_bar"].get<double>() <= PaperFigures::imep_rmse_bar &&
                     s["ca50_rmse_cad"].get<double>() <= PaperFigures::ca50_rmse_cad && viol["nox"]["count"].get<int>() == 0;
    s["goal"] = {{"imep_rmse_bar_max", PaperFigures::imep_rmse_bar}, {"ca50_rmse_cad_max", PaperFigures::ca50_rmse_cad},
                 {"nox_cycles_above_300_max", 0}, {"met", met}};
    s["model_accuracy"] = model_accuracy(training_report, res.spec.network_hash);
    s["paper"] = {{"imep_rmse_bar", PaperFigures::imep_rmse_bar},
                  {"ca50_rmse_cad", PaperFigures::ca50_rmse_cad},
                  {"nox_violations", PaperFigures::nox_violations},
                  {"nox_worst_ppm", PaperFigures::nox_worst_ppm},
                  {"solve_time_mean_us", PaperFigures::solve_mean_us},
                  {"solve_time_max_us_below", PaperFigures::solve_max_us},
                  {"model_one_step_rmse_imep_bar", PaperFigures::model_imep_rmse_bar},
                  {"model_one_step_rmse_ca50_cad", PaperFigures::model_ca50_rmse_cad},
                  {"table1_validation_rmse", {{"imep", 0.077}, {"ca50", 1.6}, {"nox", 16.0}, {"mprr", 1.7}}},
                  {"hardware", "ARM Cortex-A72 (Raspberry Pi 400, 2.2 GHz)"}};
    return s;
}

std::string paper_table(const json& s) {
    std::ostringstream t;
    const json& cfg = s["config"];
    const json& v = s["violations"];
    auto row = [&t](const std::string& what, const std::string& ours, const std::string& paper) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "  %-40s %20s   %s\n", what.c_str(), ours.c_str(), paper.c_str());
        t << buf;
    };
    auto cnt = [&v](const char* o) {
        return std::to_string(v[o]["count"].get<int>()) + " (worst " + fmt("%.4g", v[o]["worst"].get<double>()) + ")";
    };
    t << "HCCI closed loop: " << s["cycles"].get<int>() << " cycles, plant " << cfg["mismatch"].get<std::string>()
      << ", noise " << (cfg["noise"].get<bool>() ? "on (seed " + std::to_string(cfg["seed"].get<std::uint64_t>()) + ")" : "off")
      << ", " << cfg["mode"].get<std::string>() << (cfg["preview"].get<bool>() ? " with preview" : "") << ", warm-up "
      << cfg["warmup_cycles"].get<int>() << " cycles\n";
    t << "spec " << s["spec"]["hash"].get<std::string>()
      << (s["spec"]["trained"].get<bool>() ? "" : "  (description says UNTRAINED: figures are not meaningful)") << "\n";
    row("", "this run", "paper");
    row("IMEP RMSE [bar]", fmt("%.3f", s["imep_rmse_bar"].get<double>()), "0.133");
    row("CA50 RMSE [CAD]", fmt("%.3f", s["ca50_rmse_cad"].get<double>()), "1.83");
    row("NOx > 300 ppm: cycles", cnt("nox"), "1 (worst 305)");
    row("MPRR > 15 bar/CAD: cycles", cnt("mprr"), "0");
    row("IMEP outside 1-6 bar: cycles", cnt("imep"), "0");
    row("CA50 outside 0-17 CAD: cycles", cnt("ca50"), "0");
    row("hard input bound violations", "0", "0");
    const json& ts = s["solve_time_us"];
    row("solve time mean [us]", fmt("%.1f", ts["mean"].get<double>()), "1180 (Cortex-A72)");
    row("solve time p99 / max [us]", fmt("%.1f", ts["p99"].get<double>()) + " / " + fmt("%.1f", ts["max"].get<double>()),
        "- / < 1400");
    row("SQP iterations mean (max)", fmt("%.2f", s["sqp_iterations"]["mean"].get<double>()) + " (" +
                                         std::to_string(s["sqp_iterations"]["max"].get<int>()) + ")",
        "3 (fixed)");
    row("QP iterations per solve mean (max)", fmt("%.1f", s["qp_iterations"]["mean"].get<double>()) + " (" +
                                                  std::to_string(s["qp_iterations"]["max"].get<int>()) + ")",
        "n/a");
    const json& m = s["model_one_step_rmse"];
    row("model one-step RMSE in loop, IMEP [bar]", fmt("%.3f", m["imep_bar"].get<double>()), "0.09");
    row("model one-step RMSE in loop, CA50 [CAD]", fmt("%.3f", m["ca50_cad"].get<double>()), "1.27");
    const json& acc = s["model_accuracy"];
    const char* t1_names[] = {"imep", "ca50", "nox", "mprr"};
    const char* t1_paper[] = {"0.077", "1.6", "16", "1.7"};
    const char* t1_units[] = {"bar", "CAD", "ppm", "bar/CAD"};
    for (int i = 0; i < 4; ++i) {
        std::string ours = "n/a";
        if (!acc.is_null() && acc["table1"].contains(t1_names[i]) && acc["table1"][t1_names[i]].contains("validation_rmse")) {
            ours = fmt("%.3g", acc["table1"][t1_names[i]]["validation_rmse"].get<double>());
            if (acc["for_this_spec"].is_boolean() && !acc["for_this_spec"].get<bool>()) ours += " (other spec)";
        }
        row(std::string("Table 1 validation RMSE ") + t1_names[i] + " [" + t1_units[i] + "]", ours, t1_paper[i]);
    }
    row("fuel / water used [ms, sum of DOI]", fmt("%.1f", s["fuel_used_ms"].get<double>()) + " / " +
                                                  fmt("%.1f", s["water_used_ms"].get<double>()),
        "n/a");
    row("misfire or partial-burn cycles", std::to_string(s["misfire_cycles"].get<int>()), "n/a");
    std::string st;
    for (const auto& [k, n] : s["status_counts"].items()) st += (st.empty() ? "" : ", ") + k + " " + std::to_string(n.get<int>());
    t << "  status: " << st << "\n";
    t << "  goal (IMEP RMSE <= 0.133 bar, CA50 RMSE <= 1.83 CAD, no NOx cycle > 300 ppm): " << (s["goal"]["met"].get<bool>() ? "met" : "not met")
      << "\n";
    return t.str();
}

std::string cycles_csv(const Result& res) {
    std::ostringstream f;
    f << "cycle,imep_ref_bar,ca50_ref_cad,imep_bar,ca50_cad,nox_ppm,mprr_bar_per_cad,"
         "imep_pred_bar,ca50_pred_cad,nox_pred_ppm,mprr_pred_bar_per_cad,doi_fuel_ms,doi_water_ms,nvo_cad";
    for (const auto& name : res.spec.state_names) f << "," << name;
    f << ",status,sqp_iterations,qp_iterations,solve_us,feedback_us,misfire\n";
    char buf[64];
    // 17 significant digits read back as the same double: a replay (the Python binding's test) compares
    // the controls bit for bit
    auto num = [&](double x) {
        std::snprintf(buf, sizeof buf, ",%.17g", x);
        f << buf;
    };
    for (const CycleRecord& r : res.cycles) {
        f << r.cycle;
        num(r.imep_ref);
        num(r.ca50_ref);
        for (double y : r.y_meas) num(y);
        for (double y : r.y_obs_pred) num(y);
        for (double u : r.u) num(u);
        for (double x : r.x0) num(x);
        f << "," << r.status << "," << r.sqp_iterations << "," << r.qp_iterations;
        std::snprintf(buf, sizeof buf, ",%.3f,%.3f", r.solve_us, r.feedback_us);
        f << buf << "," << (r.misfire ? 1 : 0) << "\n";
    }
    return f.str();
}

void write_outputs(const std::string& dir, const Result& res, const json& summary) {
    std::filesystem::create_directories(dir);
    auto put = [&dir](const std::string& name, const std::string& text) {
        const std::string path = (std::filesystem::path(dir) / name).string();
        std::ofstream f(path, std::ios::binary);
        f << text;
        if (!f) throw std::runtime_error("cannot write '" + path + "'");
    };
    put("summary.json", summary.dump(1) + "\n");
    put("cycles.csv", cycles_csv(res));
    put("summary_table.txt", paper_table(summary));
}

}  // namespace hcci_cl
