// nmpc_bench: timing of the generated HCCI solvers (docs/performance.md is made from its output).
//
//   nmpc_bench [google benchmark flags]   Google Benchmark: NMPC cycle, QP, model step, RTI phases
//   nmpc_bench --latency N                latency distribution of N solves (>= 100000 for the table)
//   nmpc_bench --scaling M [--csv FILE]   time against the horizon, M solves per variant
//   nmpc_bench --info                     machine, flags, struct/code/stack sizes, generation and
//                                         compile times, operation counts and achieved GFLOP/s
//   nmpc_bench --kernels                  per kernel (model step, condensing, factorisations, Riccati stage,
//                                         one QP iteration): flops, median time, GFLOP/s against the
//                                         machine's measured scalar and SIMD multiply-add rate, bytes
//   nmpc_bench --all N                    --info, --latency N and --scaling N/20: the full report
//   nmpc_bench --smoke                    everything, briefly (the CTest test: no timing is judged)
// Options: --variant NAME (latency mode, repeatable; default the N = 3 variants), --cpu K (pin to core K,
// default: the last core), --rt-priority P (SCHED_FIFO at priority P), --mlockall, --cycles K (length of the recorded scenario, default 2000), --flush-subnormals
// (after recording: subnormal results and operands as 0, FTZ/DAZ on x86-64, FPCR.FZ on aarch64; for the
// float variants, whose activations and products underflow, docs/performance.md).
//
// Every solve runs on a recorded closed loop: the generated solver "hcci" (specs/hcci.json, double)
// controls the network model itself with measurement noise, IMEP reference steps every 50 cycles and a
// CA50 reference; per cycle the observer memory, the observer update's data and the references are
// recorded. The timed cycle is what the controller does once per engine cycle: the observer update,
// z0, references, solve. The scenario is cycled through; at its start each solver is re-initialised, as
// it was when the scenario was recorded. The RTI figures replay a second loop, recorded the same way
// but closed by real-time iterations, so that each RTI step starts from its own plan.
#include <benchmark/benchmark.h>

#if defined(__x86_64__) || defined(__i386__)
#include <xmmintrin.h>
#endif
#include <sched.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_config.h"  // NMPCGEN_BENCH_*: spec, tools and flags of this build (tests/bench/CMakeLists.txt)
#include "bench_registry.hpp"

namespace nb = nmpc_bench;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* kPrimary = "hcci";  // records the scenario; specs/hcci.json as it is

double now_s() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }

const nb::Variant* find_variant(const std::string& name) {
    for (const auto& v : nb::variants())
        if (v.name == name) return &v;
    return nullptr;
}

// ---------------------------------------------------------------- the recorded closed loop

struct SpecInfo {
    std::vector<double> y_lo, y_hi, u_lo, u_hi;
    std::vector<std::string> y_names;
};

SpecInfo read_spec_info(const std::string& path) {
    std::ifstream f(path);
    const nlohmann::json j = nlohmann::json::parse(f);
    SpecInfo s;
    for (const auto& o : j["outputs"]) {
        s.y_names.push_back(o["name"].get<std::string>());
        s.y_lo.push_back(o["range"][0].get<double>());
        s.y_hi.push_back(o["range"][1].get<double>());
    }
    for (const auto& i : j["inputs"]) {
        s.u_lo.push_back(i["range"][0].get<double>());
        s.u_hi.push_back(i["range"][1].get<double>());
    }
    return s;
}

// output 0 (HCCI: IMEP) steps between these fractions of its range every 50 cycles (the HCCI example's
// 2.0 .. 5.0 bar profile on the 1 .. 6 bar range), output 1 (CA50) is held at 6/17 of its range, the
// other outputs keep the spec's reference (NOx: 0, minimised).
const double kLevels[] = {0.2, 0.5, 0.3, 0.7, 0.4, 0.8, 0.2, 0.6, 0.4, 0.8, 0.3, 0.6, 0.4};
constexpr int kSegment = 50;

// rti: the loop is closed by real-time iterations (prepare, then feedback) instead of full solves, as
// run_rti() replays it: each RTI step then starts from the plan it made itself for the input that was
// applied. (Replaying the SQP loop instead would apply the SQP's inputs and measurements to RTI's plan,
// a mismatch no real loop has: its feedback QPs took 23 active-set changes, against 6 here.)
nb::Scenario record_scenario(const nb::Variant& v, const SpecInfo& si, int cycles, unsigned seed, bool rti) {
    const int nx = v.nx, ny = v.ny, nu = v.nu;
    auto inst = v.make();
    nb::Scenario sc;
    sc.nx = nx;
    sc.ny = ny;
    sc.nu = nu;
    std::vector<double> y_def(ny), ulo(nu), uhi(nu);
    inst->defaults(y_def.data(), ulo.data(), uhi.data());
    std::mt19937 rng(seed);
    std::normal_distribution<double> n01(0, 1);
    std::vector<double> xp(nx), ypp(ny), y(ny), u(nu);
    inst->plant_init(xp.data(), ypp.data());
    auto measure = [&](const std::vector<double>& u_applied) {
        inst->plant_step(xp.data(), ypp.data(), u_applied.data(), y.data());
        std::vector<double> m = y;
        for (int o = 0; o < ny; ++o) m[o] += 0.01 * (si.y_hi[o] - si.y_lo[o]) * n01(rng);  // 1 % of the range
        return m;
    };
    // observer: the model from x = 0, as hcci_model_warmup() does; memory (x, y_prev) in double
    std::vector<double> ox(nx, 0.0), oy(ny), tmp(ny);
    {
        std::vector<double> dummy(nx);
        inst->plant_init(dummy.data(), oy.data());
    }
    auto observe = [&](std::vector<double>& x, std::vector<double>& yprev, const std::vector<double>& ua,
                       const std::vector<double>& ym) {
        inst->plant_step(x.data(), yprev.data(), ua.data(), tmp.data());
        yprev = ym;
    };
    for (int j = 0; j < nu; ++j) u[j] = 0.5 * (ulo[j] + uhi[j]);
    std::vector<double> pend_x, pend_y, pend_u = u, pend_m;
    for (int w = 0; w < 30; ++w) {
        const std::vector<double> m = measure(u);
        if (w == 0) oy = m;
        pend_x = ox;
        pend_y = oy;
        pend_m = m;
        observe(ox, oy, u, m);
    }
    // the last warm-up update is the first timed cycle's observer update
    ox = pend_x;
    oy = pend_y;
    for (int k = 0; k < cycles; ++k) {
        sc.obs_x.insert(sc.obs_x.end(), ox.begin(), ox.end());
        sc.obs_y_prev.insert(sc.obs_y_prev.end(), oy.begin(), oy.end());
        sc.u_obs.insert(sc.u_obs.end(), pend_u.begin(), pend_u.end());
        sc.y_obs.insert(sc.y_obs.end(), pend_m.begin(), pend_m.end());
        std::vector<double> r = y_def;
        if (ny > 0) r[0] = si.y_lo[0] + kLevels[(k / kSegment) % 13] * (si.y_hi[0] - si.y_lo[0]);
        if (ny > 1) r[1] = si.y_lo[1] + 6.0 / 17.0 * (si.y_hi[1] - si.y_lo[1]);
        sc.ref.insert(sc.ref.end(), r.begin(), r.end());
        sc.cycles = k + 1;
        int st;
        if (!rti) {
            st = inst->cycle(sc, k);
        } else if (k == 0) {  // as run_rti(): re-initialised, the first feedback prepares at the measured z0
            inst->reset();
            inst->set_rti(true);
            st = inst->rti_feedback(sc, 0);
        } else {
            inst->rti_prepare(sc, k);
            st = inst->rti_feedback(sc, k);
        }
        if (std::getenv("NMPC_BENCH_DEBUG")) {
            const nb::SolveStats t = inst->stats();
            std::printf("record %d: status %d sqp %d qp_it %d ref0 %.3f u", k, st, t.sqp_iterations, t.qp_iterations, r[0]);
            std::vector<double> uu(nu);
            inst->control(uu.data());
            for (double x : uu) std::printf(" %.4f", x);
            std::printf(" y");
            for (int o = 0; o < ny; ++o) std::printf(" %.3f", pend_m[o]);
            std::printf("\n");
        }
        observe(ox, oy, pend_u, pend_m);  // the update the solver just did, in double
        inst->control(u.data());
        pend_u = u;
        pend_m = measure(u);
    }
    return sc;
}

// ---------------------------------------------------------------- statistics

struct Dist {
    std::vector<double> v;
    double q(double p) const {  // p-quantile (nearest rank)
        if (v.empty()) return NAN;
        std::vector<double> s = v;
        const size_t i = std::min(s.size() - 1, static_cast<size_t>(std::ceil(p * static_cast<double>(s.size()))) - (p > 0 ? 1 : 0));
        std::nth_element(s.begin(), s.begin() + static_cast<long>(i), s.end());
        return s[i];
    }
    double median() const { return q(0.5); }
    double max() const { return v.empty() ? NAN : *std::max_element(v.begin(), v.end()); }
    double min() const { return v.empty() ? NAN : *std::min_element(v.begin(), v.end()); }
    double mean() const { return v.empty() ? NAN : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size()); }
};

std::string us(double s) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", s * 1e6);
    return b;
}

void print_dist_row(const std::string& what, const Dist& d) {
    std::printf("  %-34s %9s %9s %9s %9s %9s %9s\n", what.c_str(), us(d.min()).c_str(), us(d.median()).c_str(),
                us(d.q(0.99)).c_str(), us(d.q(0.999)).c_str(), us(d.max()).c_str(), us(d.mean()).c_str());
}

void print_dist_header(const std::string& title, size_t n) {
    std::printf("\n%s (%zu samples, microseconds)\n", title.c_str(), n);
    std::printf("  %-34s %9s %9s %9s %9s %9s %9s\n", "", "min", "median", "p99", "p99.9", "max", "mean");
}

// ---------------------------------------------------------------- the scenarios of each variant

nb::Scenario* g_scenario = nullptr;      // the loop closed by full SQP solves
nb::Scenario* g_rti_scenario = nullptr;  // the loop closed by real-time iterations
unsigned g_seed = 12345;

// HCCI's network: the loops recorded with the primary; another network (own_loop): its own loops, closed
// the same way by itself on itself, recorded when first needed
const nb::Scenario& scenario_for(const nb::Variant& v, bool rti) {
    if (!v.own_loop) return rti ? *g_rti_scenario : *g_scenario;
    static std::map<std::pair<std::string, bool>, std::unique_ptr<nb::Scenario>> own;
    auto& slot = own[{v.name, rti}];
    if (!slot) slot.reset(new nb::Scenario(record_scenario(v, read_spec_info(v.spec), g_scenario->cycles, g_seed, rti)));
    return *slot;
}

// The double variant a float one is compared with: its name without the precision letter (hcci_rf3 ->
// hcci_r3, hcci_f -> hcci), the same QP method and horizon
const nb::Variant* double_counterpart(const nb::Variant& v) {
    std::string n = v.name;
    const auto f = n.find('f', n.find('_') == std::string::npos ? 0 : n.find('_'));
    if (f == std::string::npos) return nullptr;
    n.erase(f, 1);
    if (!n.empty() && n.back() == '_') n.pop_back();
    const nb::Variant* d = find_variant(n);
    return d && !d->is_float && d->N == v.N && d->qp_method == v.qp_method ? d : nullptr;
}

// float against double on the recorded loop: both replay every cycle of the scenario (the same observer
// data and references); per cycle the largest difference of the first control over the inputs, in % of
// each input's range
void print_float_accuracy(const nb::Variant& vf, const nb::Scenario& sc) {
    const nb::Variant* vd = double_counterpart(vf);
    if (!vd) return;
    const SpecInfo si = read_spec_info(vf.spec);
    auto a = vf.make(), b = vd->make();
    Dist d;
    std::vector<double> uf(static_cast<size_t>(sc.nu)), ud(static_cast<size_t>(sc.nu));
    for (int k = 0; k < sc.cycles; ++k) {
        a->cycle(sc, k);
        b->cycle(sc, k);
        a->control(uf.data());
        b->control(ud.data());
        double e = 0;
        for (int j = 0; j < sc.nu; ++j)
            e = std::max(e, 100.0 * std::fabs(uf[static_cast<size_t>(j)] - ud[static_cast<size_t>(j)]) /
                                (si.u_hi[static_cast<size_t>(j)] - si.u_lo[static_cast<size_t>(j)]));
        d.v.push_back(e);
    }
    std::printf("  first control against %s (double), %d cycles of the recorded loop, %% of the input range: median %.2e, p99 %.2e, max %.2e\n",
                vd->name.c_str(), sc.cycles, d.median(), d.q(0.99), d.max());
}

// ---------------------------------------------------------------- latency mode

struct LatencyResult {
    Dist total, lin, qp, per_qp, ls, qp_iter, sqp_iter, backtracks;
    Dist warm;  // total without the first solve after each reset (a cold start: no plan to shift, empty cache)
    std::vector<double> best;  // per scenario cycle: the fastest of its repeats (the work, without the machine's noise)
    // per scenario cycle, from its first timed repeat (every repeat does the same work): what the work was
    struct CycleWork {
        int backtracks = -1, qp_iterations = 0, sqp_iterations = 0;
        unsigned long cache_misses = 0;
        double time_qp = 0, time_linearize = 0, time_line_search = 0;
    };
    std::vector<CycleWork> work;
    std::map<int, long> status;
    unsigned long cache_lookups = 0, cache_hits = 0;  // the solver's Jacobian cache over the timed cycles
};

LatencyResult run_full(const nb::Variant& v, const nb::Scenario& sc, long n, bool warm_up = true) {
    auto inst = v.make();
    LatencyResult r;
    r.total.v.reserve(static_cast<size_t>(n));
    r.best.assign(static_cast<size_t>(sc.cycles), INFINITY);
    r.work.assign(static_cast<size_t>(sc.cycles), {});
    const long warm = warm_up ? std::min<long>(sc.cycles, 1000) : 0;
    std::pair<unsigned long, unsigned long> cache_before{0, 0};
    for (long it = -warm; it < n; ++it) {
        const int k = static_cast<int>(((it % sc.cycles) + sc.cycles) % sc.cycles);
        if (k == 0) {
            inst->reset();
            cache_before = {0, 0};
        }
        const auto t0 = Clock::now();
        const int st = inst->cycle(sc, k);
        const auto t1 = Clock::now();
        const auto cache_after = inst->solver_cache_counts();
        const unsigned long misses = (cache_after.first - cache_before.first) - (cache_after.second - cache_before.second);
        if (it >= 0) {
            r.cache_lookups += cache_after.first - cache_before.first;
            r.cache_hits += cache_after.second - cache_before.second;
        }
        cache_before = cache_after;
        if (it < 0) continue;
        const nb::SolveStats s = inst->stats();
        auto& w = r.work[static_cast<size_t>(k)];
        if (w.backtracks < 0) {
            w.backtracks = s.line_search_steps;
            w.qp_iterations = s.qp_iterations;
            w.sqp_iterations = s.sqp_iterations;
            w.cache_misses = misses;
        }
        if (std::chrono::duration<double>(t1 - t0).count() <= r.best[static_cast<size_t>(k)]) {  // the phases of the fastest repeat
            w.time_qp = s.time_qp;
            w.time_linearize = s.time_linearize;
            w.time_line_search = s.time_line_search;
        }
        r.total.v.push_back(std::chrono::duration<double>(t1 - t0).count());
        r.best[static_cast<size_t>(k)] = std::min(r.best[static_cast<size_t>(k)], r.total.v.back());
        if (k != 0) r.warm.v.push_back(r.total.v.back());
        r.lin.v.push_back(s.time_linearize);
        r.qp.v.push_back(s.time_qp);
        r.per_qp.v.push_back(s.sqp_iterations > 0 ? s.time_qp / s.sqp_iterations : 0.0);
        r.ls.v.push_back(s.time_line_search);
        r.qp_iter.v.push_back(s.sqp_iterations > 0 ? static_cast<double>(s.qp_iterations) / s.sqp_iterations : 0.0);
        r.sqp_iter.v.push_back(s.sqp_iterations);
        r.backtracks.v.push_back(s.line_search_steps);
        ++r.status[st];
    }
    return r;
}

// The work of the cycles that set the tail: the slowest scenario cycles by the fastest of their repeats,
// with what they did (backtracks, active-set changes or IPM iterations, Jacobian cache misses) against
// the scenario's median cycle. k mod 50 = 0 are the IMEP reference steps, k = 0 the cold start.
void print_slowest_cycles(const LatencyResult& r, const nb::Scenario& sc, int count) {
    std::vector<int> order;
    for (int k = 0; k < sc.cycles; ++k)
        if (std::isfinite(r.best[static_cast<size_t>(k)])) order.push_back(k);
    if (order.empty()) return;
    std::sort(order.begin(), order.end(), [&](int a, int b) { return r.best[static_cast<size_t>(a)] > r.best[static_cast<size_t>(b)]; });
    std::vector<double> bt, qi, cm;
    for (int k : order) {
        const auto& w = r.work[static_cast<size_t>(k)];
        bt.push_back(w.backtracks);
        qi.push_back(w.qp_iterations);
        cm.push_back(static_cast<double>(w.cache_misses));
    }
    auto med = [](std::vector<double> v) { std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end()); return v[v.size() / 2]; };
    std::printf("  slowest scenario cycles (fastest of their repeats; the median cycle: %.0f backtracks, %.0f QP iterations, %.0f cache misses)\n",
                med(bt), med(qi), med(cm));
    std::printf("  %8s %8s %8s %10s %10s %9s %9s %9s\n", "cycle", "k mod 50", "us", "backtracks", "QP its", "misses", "QP us", "ls us");
    for (int i = 0; i < count && i < static_cast<int>(order.size()); ++i) {
        const int k = order[static_cast<size_t>(i)];
        const auto& w = r.work[static_cast<size_t>(k)];
        std::printf("  %8d %8d %8s %10d %10d %9lu %9s %9s\n", k, k % kSegment, us(r.best[static_cast<size_t>(k)]).c_str(), w.backtracks,
                    w.qp_iterations, w.cache_misses, us(w.time_qp).c_str(), us(w.time_line_search).c_str());
    }
}

struct RtiResult {
    Dist prepare, feedback, step, qp_iter;
    std::map<int, long> status;  // of the feedbacks
};

RtiResult run_rti(const nb::Variant& v, const nb::Scenario& sc, long n) {
    auto inst = v.make();
    RtiResult r;
    const long warm = std::min<long>(sc.cycles, 1000);
    for (long it = -warm; it < n; ++it) {
        const int k = static_cast<int>(((it % sc.cycles) + sc.cycles) % sc.cycles);
        if (k == 0) {  // re-initialised: the first feedback prepares at the measured z0 (untimed)
            inst->reset();
            inst->set_rti(true);
            inst->rti_feedback(sc, 0);
            continue;
        }
        const auto t0 = Clock::now();
        inst->rti_prepare(sc, k);
        const auto t1 = Clock::now();
        const int st = inst->rti_feedback(sc, k);
        const auto t2 = Clock::now();
        if (it < 0) continue;
        ++r.status[st];
        r.prepare.v.push_back(std::chrono::duration<double>(t1 - t0).count());
        r.feedback.v.push_back(std::chrono::duration<double>(t2 - t1).count());
        r.step.v.push_back(std::chrono::duration<double>(t2 - t0).count());
        r.qp_iter.v.push_back(inst->stats().qp_iterations);
    }
    return r;
}

// QP snapshots taken along the scenario (the last QP of each solve), then solved in turn
std::unique_ptr<nb::Instance> qp_instance(const nb::Variant& v, const nb::Scenario& sc, size_t max_snapshots) {
    auto inst = v.make();
    const size_t budget = std::max<size_t>(16, (64u << 20) / std::max<size_t>(1, v.qp_bytes));  // <= 64 MB
    const size_t want = std::min(max_snapshots, budget);
    const int stride = std::max(1, static_cast<int>(sc.cycles / static_cast<int>(want)));
    for (int k = 0; k < sc.cycles && inst->qp_snapshots() < want; ++k) {
        inst->cycle(sc, k);
        if (k % stride == 0) inst->snapshot_qp();
    }
    return inst;
}

struct QpResultDist {
    Dist time, iter;
    long failures = 0, stalled = 0;
};

// in_cache: each recorded QP is first copied into one working struct (untimed), as the solver's QP is
// warm in the cache after build_qp(); else the recorded structs are solved where they lie, one after
// the other (512 of 72 kB for HCCI's active set: every solve starts with its struct out of the caches)
QpResultDist run_qp(nb::Instance& inst, long n, bool in_cache) {
    QpResultDist r;
    const size_t m = inst.qp_snapshots();
    for (long it = -static_cast<long>(std::min<size_t>(m, 200)); it < n; ++it) {
        const size_t j = static_cast<size_t>((it + static_cast<long>(m) * 1000) % static_cast<long>(m));
        if (in_cache) inst.load_qp_snapshot(j);
        const auto t0 = Clock::now();
        const int st = in_cache ? inst.solve_loaded_qp() : inst.solve_qp_snapshot(j);
        const auto t1 = Clock::now();
        if (it < 0) continue;
        r.time.v.push_back(std::chrono::duration<double>(t1 - t0).count());
        r.iter.v.push_back(inst.last_qp_iterations());
        r.failures += st != 0 && st != 5;  // 5: an interior point's QP_STALLED, which the SQP accepts
        r.stalled += st == 5;
    }
    return r;
}

// what: 0 step_jac, 1 step, 2 observer update, 3 step_jac through the Jacobian cache; on `use` if given
Dist run_model(const nb::Variant& v, const nb::Scenario& sc, long n, int what, nb::Instance* use = nullptr) {
    std::unique_ptr<nb::Instance> own;
    if (!use) {
        own = v.make();
        use = own.get();
    }
    nb::Instance* inst = use;
    Dist d;
    // batches of 16 calls: one call (~1-3 us) is close to the clock's resolution and overhead
    constexpr int kBatch = 16;
    for (long it = -200; it < n; ++it) {
        const int k0 = static_cast<int>((it + 1000L * sc.cycles) % sc.cycles);
        const auto t0 = Clock::now();
        for (int b = 0; b < kBatch; ++b) {
            const int k = (k0 + b) % sc.cycles;
            if (what == 0) inst->model_step_jac(sc, k);
            else if (what == 3) inst->model_step_jac_cached(sc, k);
            else if (what == 1) inst->model_step(sc, k);
            else inst->model_observe(sc, k);
        }
        const auto t1 = Clock::now();
        if (it >= 0) d.v.push_back(std::chrono::duration<double>(t1 - t0).count() / kBatch);
    }
    return d;
}

std::vector<const nb::Variant*> primary_variants() {
    std::vector<const nb::Variant*> out;
    for (const auto& v : nb::variants())
        if (v.N == 3) out.push_back(&v);
    return out;
}

// The machine's own tail: a fixed amount of register-only arithmetic (a dependent multiply-add chain, no
// memory traffic, no branches that depend on data) timed like a cycle. Its spread over its median is what
// interrupts, the hypervisor and other tenants add to any work of that length on this machine; the solver's
// p99.9 cannot be expected below its work's p99.9 plus this.
double constant_work(long steps) {
    volatile double seed = 1.0;
    double x = seed, a = 0.999999, b = 1e-6;
    for (long i = 0; i < steps; ++i) x = x * a + b;
    return x;
}

void print_noise_floor(long n, double target_seconds) {
    long steps = 1000;
    for (int round = 0; round < 20; ++round) {  // calibrate the chain to about target_seconds (median of 201)
        Dist d;
        for (int i = 0; i < 201; ++i) {
            const auto t0 = Clock::now();
            benchmark::DoNotOptimize(constant_work(steps));
            d.v.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
        }
        const double ratio = target_seconds / d.median();
        if (ratio > 0.98 && ratio < 1.02) break;
        steps = std::max(1L, static_cast<long>(static_cast<double>(steps) * ratio));
    }
    Dist d;
    d.v.reserve(static_cast<size_t>(n));
    for (long i = 0; i < n; ++i) {
        const auto t0 = Clock::now();
        benchmark::DoNotOptimize(constant_work(steps));
        d.v.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
    print_dist_header("the machine's noise on constant work of the cycle's median length (" + std::to_string(steps) +
                          " dependent multiply-adds, registers only)", d.v.size());
    print_dist_row("constant work", d);
    std::printf("  over its median: p99 +%.2f us, p99.9 +%.2f us (what the machine adds; the work never changes)\n",
                (d.q(0.99) - d.median()) * 1e6, (d.q(0.999) - d.median()) * 1e6);
}

void latency_report(long n, const std::vector<std::string>& names) {
    std::vector<const nb::Variant*> vs;
    if (names.empty()) vs = primary_variants();
    for (const auto& name : names) {
        const nb::Variant* v = find_variant(name);
        if (!v) { std::fprintf(stderr, "nmpc_bench: no variant %s\n", name.c_str()); std::exit(2); }
        vs.push_back(v);
    }
    for (const nb::Variant* v : vs) {
        std::printf("\n==== %s: N = %d, NZ = %d, NU = %d, NG = %d, %s, QP %s ====\n", v->name.c_str(), v->N, v->nz, v->nu,
                    v->ng, v->is_float ? "float" : "double", v->qp_method.c_str());
        const nb::Scenario& sc = scenario_for(*v, false);
        const nb::Scenario& sc_rti = scenario_for(*v, true);
        if (v->own_loop) std::printf("  (its own network: the loops recorded with %s itself, %s)\n", v->name.c_str(), v->spec.c_str());
        const LatencyResult r = run_full(*v, sc, n);
        print_dist_header("full NMPC cycle: observer update + solve (" + std::to_string(static_cast<int>(r.sqp_iter.max())) +
                              " SQP iterations at most)", r.total.v.size());
        print_dist_row("cycle (observer + SQP solve)", r.total);
        print_dist_row("  linearisation (all iterations)", r.lin);
        print_dist_row("  QP (all iterations)", r.qp);
        print_dist_row("  QP per SQP iteration", r.per_qp);
        print_dist_row("  line search", r.ls);
        if (n >= 2L * sc.cycles) {  // every scenario cycle repeated: the tail that is work, not interruptions
            Dist best, best_warm;
            for (size_t k = 0; k < r.best.size(); ++k)
                if (std::isfinite(r.best[k])) {
                    best.v.push_back(r.best[k]);
                    if (k != 0) best_warm.v.push_back(r.best[k]);
                }
            print_dist_row("cycle, fastest of its " + std::to_string(n / sc.cycles) + " repeats", best);
            // the scenario restarts (solver_init) at its cycle 0: n / cycles cold starts among the samples,
            // which a loop that runs on has once
            print_dist_row("cycle, without the cold starts", r.warm);
            print_dist_row("  fastest of its repeats", best_warm);
            print_slowest_cycles(r, sc, 12);
            if (v == vs.front()) print_noise_floor(n, r.total.median());
        }
        std::printf("  SQP iterations per solve: mean %.2f, max %.0f; IPM iterations per QP: median %.1f, mean %.2f, min %.0f, max %.1f\n",
                    r.sqp_iter.mean(), r.sqp_iter.max(), r.qp_iter.median(), r.qp_iter.mean(), r.qp_iter.min(), r.qp_iter.max());
        std::printf("  line-search backtracks per solve: mean %.3f, max %.0f; solves with one or more: %.2f %%\n", r.backtracks.mean(),
                    r.backtracks.max(),
                    100.0 * static_cast<double>(std::count_if(r.backtracks.v.begin(), r.backtracks.v.end(), [](double b) { return b > 0; })) /
                        static_cast<double>(r.backtracks.v.size()));
        std::printf("  status counts:");
        for (const auto& [st, c] : r.status) std::printf(" %d: %ld", st, c);
        std::printf("\n");
        if (v->is_float) print_float_accuracy(*v, sc);
        if (r.cache_lookups > 0)
            std::printf("  Jacobian cache: %.1f %% of %lu block lookups hit (%.1f lookups per cycle)\n",
                        100.0 * static_cast<double>(r.cache_hits) / static_cast<double>(r.cache_lookups), r.cache_lookups,
                        static_cast<double>(r.cache_lookups) / static_cast<double>(r.total.v.size()));
        else
            std::printf("  Jacobian cache: not used (opt.jacobian_cache = 0, or no piecewise-linear block)\n");
        {
            auto inst = qp_instance(*v, sc, 512);
            const QpResultDist q = run_qp(*inst, n, true);
            const QpResultDist qc = run_qp(*inst, n, false);
            print_dist_header("one QP, cold start (recorded QPs of the scenario, " + std::to_string(inst->qp_snapshots()) + " distinct)", q.time.v.size());
            print_dist_row("QP solve (struct in cache)", q.time);
            print_dist_row("QP solve (struct not cached)", qc.time);
            std::printf("  IPM iterations: median %.0f, mean %.2f, min %.0f, max %.0f; failures %ld, stalled %ld\n", q.iter.median(),
                        q.iter.mean(), q.iter.min(), q.iter.max(), q.failures, q.stalled);
        }
        {
            const RtiResult r2 = run_rti(*v, sc_rti, n);
            print_dist_header("RTI (prepare before the measurement, feedback after it; the loop recorded with RTI)", r2.step.v.size());
            print_dist_row("preparation (shift, linearise)", r2.prepare);
            print_dist_row("feedback (observer + QP + plan)", r2.feedback);
            print_dist_row("whole RTI step", r2.step);
            std::printf("  IPM iterations per feedback QP: median %.0f, mean %.2f, max %.0f; feedback status counts:", r2.qp_iter.median(),
                        r2.qp_iter.mean(), r2.qp_iter.max());
            for (const auto& [st, c] : r2.status) std::printf(" %d: %ld", st, c);
            std::printf("\n");
        }
        {
            const long m = std::max<long>(1000, n / 10);
            print_dist_header("model (batches of 16 calls; per call)", static_cast<size_t>(m));
            print_dist_row("model step with Jacobians", run_model(*v, sc, m, 0));
            {
                auto probe = v->make();  // the hit rate of the cached run below, on the same points
                const Dist d = run_model(*v, sc, m, 3, probe.get());
                const auto c = probe->model_cache_counts();
                print_dist_row("  through the Jacobian cache", d);
                if (c.first > 0)
                    std::printf("  (the cached calls: %.1f %% of %lu block lookups hit; consecutive observer points of the scenario)\n",
                                100.0 * static_cast<double>(c.second) / static_cast<double>(c.first), c.first);
            }
            print_dist_row("model step (forward only)", run_model(*v, sc, m, 1));
            print_dist_row("observer update", run_model(*v, sc, m, 2));
        }
    }
}

// ---------------------------------------------------------------- time against N

void scaling_report(long n, const std::string& csv) {
    std::vector<const nb::Variant*> vs;
    for (const auto& v : nb::variants()) vs.push_back(&v);
    std::sort(vs.begin(), vs.end(), [](const nb::Variant* a, const nb::Variant* b) {
        return std::make_tuple(a->is_float, a->qp_method, a->N, a->name) < std::make_tuple(b->is_float, b->qp_method, b->N, b->name);
    });
    std::ofstream f;
    if (!csv.empty()) {
        f.open(csv);
        f << "variant,precision,qp_method,N,solve_median_us,solve_p99_us,qp_median_us,qp_iterations_mean,qp_us_per_iteration,"
             "qp_us_per_iteration_per_stage,qp_us_per_stage,lin_median_us\n";
    }
    std::printf("\ntime against the horizon (%ld solves and %ld QPs per variant; QP: recorded QPs of the scenario)\n", n, n);
    std::printf("  %-14s %-6s %-9s %4s %10s %10s %10s %8s %10s %12s %10s\n", "variant", "prec", "qp", "N", "solve med", "solve p99",
                "QP med", "IPM it", "us/it", "us/it/stage", "lin med");
    for (const nb::Variant* v : vs) {
        const nb::Scenario& sc = scenario_for(*v, false);
        const LatencyResult r = run_full(*v, sc, n);
        auto inst = qp_instance(*v, sc, 256);
        // not cached, as docs/performance_scaling.csv was measured (before the in-cache mode existed)
        const QpResultDist q = run_qp(*inst, n, false);
        const double qmed = q.time.median(), it = q.iter.mean();
        // per iteration: the QP time over its iteration count, median over the recorded QPs
        Dist per_it;
        for (size_t i = 0; i < q.time.v.size(); ++i) per_it.v.push_back(q.time.v[i] / std::max(1.0, q.iter.v[i]));
        const double pit = per_it.median();
        std::printf("  %-14s %-6s %-9s %4d %10s %10s %10s %8.2f %10s %12s %10s\n", v->name.c_str(), v->is_float ? "float" : "double",
                    v->qp_method.c_str(), v->N, us(r.total.median()).c_str(), us(r.total.q(0.99)).c_str(), us(qmed).c_str(), it,
                    us(pit).c_str(), us(pit / v->N).c_str(), us(r.lin.median()).c_str());
        if (f)
            f << v->name << ',' << (v->is_float ? "float" : "double") << ',' << v->qp_method << ',' << v->N << ',' << r.total.median() * 1e6
              << ',' << r.total.q(0.99) * 1e6 << ',' << qmed * 1e6 << ',' << it << ',' << pit * 1e6 << ',' << pit / v->N * 1e6 << ','
              << qmed / v->N * 1e6 << ',' << r.lin.median() * 1e6 << '\n';
    }
}

// ---------------------------------------------------------------- machine, sizes, stack, flops

std::string cpu_model() {
    std::ifstream f("/proc/cpuinfo");
    std::string line, model = "unknown", mhz, flags;
    int cpus = 0;
    while (std::getline(f, line)) {
        auto val = [&] { auto p = line.find(':'); return p == std::string::npos ? std::string() : line.substr(p + 2); };
        if (line.rfind("model name", 0) == 0) { model = val(); ++cpus; }
        else if (line.rfind("cpu MHz", 0) == 0 && mhz.empty()) mhz = val();
        else if (line.rfind("flags", 0) == 0 && flags.empty()) flags = val();
    }
    std::string simd;
    for (const char* x : {"sse2", "avx", "avx2", "fma", "avx512f"})
        if ((" " + flags + " ").find(std::string(" ") + x + " ") != std::string::npos) simd += std::string(simd.empty() ? "" : " ") + x;
    return model + " (" + std::to_string(cpus) + " logical CPUs, " + (mhz.empty() ? "?" : mhz) + " MHz reported, " + simd + ")";
}

std::string run_capture(const std::string& cmd) {
    std::string out;
    if (FILE* p = popen(cmd.c_str(), "r")) {
        char buf[4096];
        size_t k;
        while ((k = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, k);
        pclose(p);
    }
    return out;
}

std::string replace_suffix(const std::string& s, const std::string& from, const std::string& to) {
    return s.size() >= from.size() && s.compare(s.size() - from.size(), from.size(), from) == 0 ? s.substr(0, s.size() - from.size()) + to : s;
}

// worst static stack depth from -fcallgraph-info=su: the longest path through the call graph, each
// function weighted with its frame; calls into libm count 0 (not measured here)
struct StackInfo {
    long worst = -1;
    std::string path;
    long largest_frame = 0;
    std::string largest_name;
};

StackInfo stack_info(const std::vector<std::string>& objects, const std::string& root) {
    std::map<std::string, long> frame;
    std::map<std::string, std::string> label;
    std::map<std::string, std::set<std::string>> calls;
    for (const auto& o : objects) {
        std::ifstream f(replace_suffix(o, ".o", ".ci"));
        std::string line;
        while (std::getline(f, line)) {
            auto field = [&](const std::string& key) {
                const auto p = line.find(key + ": \"");
                if (p == std::string::npos) return std::string();
                const auto b = p + key.size() + 3, e = line.find('"', b);
                return line.substr(b, e - b);
            };
            if (line.rfind("node:", 0) == 0) {
                const std::string t = field("title"), l = field("label");
                const auto nl = l.find("\\n");
                label[t] = l.substr(0, nl);
                const auto by = l.find(" bytes");
                if (by != std::string::npos) {
                    auto b = l.rfind("\\n", by);
                    frame[t] = std::atol(l.substr(b + 2, by - b - 2).c_str());
                }
            } else if (line.rfind("edge:", 0) == 0) {
                calls[field("sourcename")].insert(field("targetname"));
            }
        }
    }
    StackInfo s;
    for (const auto& [t, fr] : frame)
        if (fr > s.largest_frame) { s.largest_frame = fr; s.largest_name = label[t]; }
    // titles of external functions are their plain names; resolve root by label
    std::string root_title;
    for (const auto& [t, l] : label)
        if (l == root) root_title = t;
    if (root_title.empty()) return s;
    std::map<std::string, std::pair<long, std::string>> memo;
    std::function<std::pair<long, std::string>(const std::string&, int)> depth = [&](const std::string& t, int guard) -> std::pair<long, std::string> {
        if (guard > 64) return {0, "(recursion?)"};
        auto m = memo.find(t);
        if (m != memo.end()) return m->second;
        std::pair<long, std::string> best{0, ""};
        for (const auto& c : calls[t]) {
            auto d = depth(c, guard + 1);
            if (d.first > best.first || best.second.empty()) best = d;
        }
        const long own = frame.count(t) ? frame[t] : 0;
        std::pair<long, std::string> r{own + best.first, label[t] + (best.second.empty() ? "" : " > " + best.second)};
        memo[t] = r;
        return r;
    };
    const auto d = depth(root_title, 0);
    s.worst = d.first;
    s.path = d.second;
    return s;
}

// The core's scalar floating-point rate: 16 independent multiply-add chains, not vectorised. Without
// -mfma the compiler issues a separate multiply and add (2 flops); with it one FMA (2 flops).
__attribute__((noinline, optimize("no-tree-vectorize", "no-tree-slp-vectorize"))) double scalar_peak_kernel(long n, double a, double b) {
    double x0 = 1, x1 = 2, x2 = 3, x3 = 4, x4 = 5, x5 = 6, x6 = 7, x7 = 8, x8 = 9, x9 = 10, x10 = 11, x11 = 12, x12 = 13, x13 = 14,
           x14 = 15, x15 = 16;
    for (long i = 0; i < n; ++i) {
        x0 = x0 * a + b; x1 = x1 * a + b; x2 = x2 * a + b; x3 = x3 * a + b;
        x4 = x4 * a + b; x5 = x5 * a + b; x6 = x6 * a + b; x7 = x7 * a + b;
        x8 = x8 * a + b; x9 = x9 * a + b; x10 = x10 * a + b; x11 = x11 * a + b;
        x12 = x12 * a + b; x13 = x13 * a + b; x14 = x14 * a + b; x15 = x15 * a + b;
    }
    return x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7 + x8 + x9 + x10 + x11 + x12 + x13 + x14 + x15;
}

double scalar_peak_gflops() {
    volatile double a = 0.999999, b = 1e-7;
    double best = 0;
    for (int rep = 0; rep < 5; ++rep) {
        const long n = 20'000'000;
        const double t0 = now_s();
        volatile double r = scalar_peak_kernel(n, a, b);
        (void)r;
        const double t = now_s() - t0;
        best = std::max(best, 32.0 * static_cast<double>(n) / t / 1e9);
    }
    return best;
}

// the multiply-add rate of the build's ISA (simd_rate.c, compiled as the generated C): 12 independent
// chains of width-wide vectors (1: scalar), best of 20 runs of 5 10^6 steps
extern "C" double nmpc_bench_rate_v1(long n, double a, double b);
extern "C" double nmpc_bench_rate_v2(long n, double a, double b);
extern "C" double nmpc_bench_rate_v4(long n, double a, double b);
extern "C" int nmpc_bench_rate_widest(void);
extern "C" const char* nmpc_bench_rate_isa(void);

double simd_rate_gflops(int width) {
    volatile double a = 0.999999, b = 1e-7;
    double best = 0;
    for (int rep = 0; rep < 20; ++rep) {  // (the best of many short runs: other tenants of the core come and go)
        const long n = 5'000'000;
        const double t0 = now_s();
        volatile double r = width == 4 ? nmpc_bench_rate_v4(n, a, b) : width == 2 ? nmpc_bench_rate_v2(n, a, b) : nmpc_bench_rate_v1(n, a, b);
        (void)r;
        const double t = now_s() - t0;
        best = std::max(best, 2.0 * 12 * width * static_cast<double>(n) / t / 1e9);
    }
    return best;
}

// One row of the kernel table: flops, median time, the rate achieved, the time at the bound (the flops at
// the widest measured multiply-add rate) and the ratio to it, the bytes of the operands and the flops per
// byte; per stage where the kernel runs over the stages
void print_kernel_row(const std::string& name, const nb::OpCounts& ops, double seconds, long bytes, int stages, double bound_gflops) {
    const double f = static_cast<double>(ops.flops());
    const double bound = f / bound_gflops / 1e9;
    char per_stage[32] = "";
    if (stages > 0) std::snprintf(per_stage, sizeof per_stage, "%.3f", seconds / stages * 1e6);
    char intensity[32] = "";
    if (bytes > 0) std::snprintf(intensity, sizeof intensity, "%.2f", f / static_cast<double>(bytes));
    char bytes_text[32] = "";
    if (bytes > 0) std::snprintf(bytes_text, sizeof bytes_text, "%ld", bytes);
    std::printf("  %-52s %9lld %5lld %9.3f %9s %7.2f %9.3f %6.1f %8s %6s\n", name.c_str(), ops.flops(), ops.sqrt + ops.transcendental,
                seconds * 1e6, per_stage, f / seconds / 1e9, bound * 1e6, seconds / bound, bytes_text, intensity);
}

void kernels_report() {
    const double scalar = simd_rate_gflops(1), v2 = simd_rate_gflops(2);
    const int widest = nmpc_bench_rate_widest();
    const double v4 = widest >= 4 ? simd_rate_gflops(4) : 0;
    const double bound = std::max(v2, v4);
    std::printf("\n==== kernels: operation counts, time, and the machine's multiply-add rate ====\n");
    std::printf("  CPU: %s\n", cpu_model().c_str());
    std::printf("  flags of the generated C: %s (ISA macros: %s)\n", NMPCGEN_BENCH_C_FLAGS_TEXT, nmpc_bench_rate_isa());
    std::printf("  multiply + add (no FMA), 12 independent chains, measured: scalar %.2f GFLOP/s, 2-wide %.2f GFLOP/s", scalar, v2);
    if (widest >= 4) std::printf(", 4-wide %.2f GFLOP/s", v4);
    else std::printf(" (no 4-wide: the build's ISA has no 256-bit vectors)");
    std::printf("\n  bound: the flops at %.2f GFLOP/s (the widest); one dependent chain runs at a fraction of it (its latency)\n", bound);
    for (const auto& fr : nb::flop_reporters()) {
        const nb::Variant* v = find_variant(fr.name);
        if (!v) continue;
        const nb::Scenario& sc = scenario_for(*v, false);
        const int k = std::min(sc.cycles - 1, 200);
        const nb::FlopReport r = fr.report(sc, k, true);
        std::printf("\n  %s: N = %d, NZ = %d, NU = %d, NG = %d, QP %s, %s (the QP of cycle %d of the scenario)\n", v->name.c_str(), v->N, v->nz,
                    v->nu, v->ng, v->qp_method.c_str(), v->is_float ? "float" : "double", k);
        std::printf("  %-52s %9s %5s %9s %9s %7s %9s %6s %8s %6s\n", "kernel", "flops", "sqrt+", "us", "us/stage", "GFLOP/s", "bound us",
                    "ratio", "bytes", "flop/B");
        const Dist tj = run_model(*v, sc, 20000, 0), tf = run_model(*v, sc, 20000, 1);
        // the model's operands: its weights dominate (read once per step); not counted here, so no intensity
        print_kernel_row("model step with Jacobians", r.step_jac, tj.median(), 0, 0, bound);
        print_kernel_row("model step (forward only)", r.step, tf.median(), 0, 0, bound);
        for (const auto& row : r.kernels) print_kernel_row(row.name, row.ops, row.seconds, row.bytes, row.stages, bound);
    }
    std::printf("  (sqrt+: square roots and exp/tanh, not in the flops; bytes: the operands read and written once)\n");
}

void info_report(bool timing_of_tools) {
    std::printf("==== machine and build ====\n");
    std::printf("  CPU: %s\n", cpu_model().c_str());
    std::printf("  compiler: %s\n", NMPCGEN_BENCH_COMPILER);
    std::printf("  flags of the generated C: %s\n", NMPCGEN_BENCH_C_FLAGS_TEXT);
    std::printf("  flags of this benchmark: %s\n", NMPCGEN_BENCH_CXX_FLAGS_TEXT);
    {
        cpu_set_t set;
        if (sched_getaffinity(0, sizeof set, &set) == 0) {
            std::printf("  pinned to CPU(s):");
            for (int c = 0; c < CPU_SETSIZE; ++c)
                if (CPU_ISSET(c, &set)) std::printf(" %d", c);
            std::printf("\n");
        }
    }
    const double peak = scalar_peak_gflops();
    std::printf("  scalar multiply-add rate (16 independent chains, measured): %.2f GFLOP/s\n", peak);

    std::printf("\n==== sizes (struct, code of the generated library, worst static stack depth) ====\n");
    std::printf("  %-14s %4s %-6s %-9s %12s %10s %10s %10s %12s  %s\n", "variant", "N", "prec", "qp", "solver B", "qp B", "text B",
                "data+bss B", "stack B", "deepest path");
    for (const auto& v : nb::variants()) {
        long text = 0, data = 0;
        std::string cmd = "size";
        for (const auto& o : v.objects) cmd += " '" + o + "'";
        std::istringstream out(run_capture(cmd + " 2>/dev/null"));
        std::string line;
        std::getline(out, line);  // header
        while (std::getline(out, line)) {
            long t, d, b;
            if (std::sscanf(line.c_str(), "%ld %ld %ld", &t, &d, &b) == 3) { text += t; data += d + b; }
        }
        const StackInfo st = stack_info(v.objects, v.name + "_solver_solve");
        std::printf("  %-14s %4d %-6s %-9s %12zu %10zu %10ld %10ld %12ld  %s\n", v.name.c_str(), v.N, v.is_float ? "float" : "double",
                    v.qp_method.c_str(), v.solver_bytes, v.qp_bytes, text, data, st.worst, st.path.c_str());
    }
    std::printf("  (stack: -fcallgraph-info=su of the generated library, longest call path from <name>_solver_solve;\n"
                "   libm calls such as exp/tanh are not included)\n");

    if (timing_of_tools) {
        std::printf("\n==== generation and compilation of %s ====\n", NMPCGEN_BENCH_SPEC);
        char tmpl[] = "/tmp/nmpc_bench_XXXXXX";
        if (char* dir = mkdtemp(tmpl)) {
            const std::string d = dir;
            const double t0 = now_s();
            const int rc = std::system((std::string("'") + NMPCGEN_BENCH_NMPCGEN + "' generate '" + NMPCGEN_BENCH_SPEC + "' -o '" + d +
                                        "/gen' -q").c_str());
            const double t1 = now_s();
            std::printf("  nmpcgen generate: %.3f s (exit %d)\n", t1 - t0, rc);
            double total = 0;
            for (const char* part : {"model", "qp", "solver"}) {
                const std::string c = std::string("'") + NMPCGEN_BENCH_CC + "' " + NMPCGEN_BENCH_C_FLAGS_TEXT + " -std=c99 -c '" + d + "/gen/" +
                                      kPrimary + "_" + part + ".c' -o '" + d + "/" + part + ".o'";
                const double c0 = now_s();
                const int r2 = std::system(c.c_str());
                const double c1 = now_s();
                total += c1 - c0;
                std::printf("  compile %s_%s.c: %.3f s (exit %d)\n", kPrimary, part, c1 - c0, r2);
            }
            std::printf("  compile, all generated sources (one after the other): %.3f s\n", total);
            std::system(("rm -rf '" + d + "'").c_str());
        }
    }

    std::printf("\n==== operation counts (C++ copy of the generated code with counting reals) ====\n");
    for (const auto& fr : nb::flop_reporters()) {
        const nb::Variant* v = find_variant(fr.name);
        if (!v) continue;
        const nb::Scenario& sc = scenario_for(*v, false);
        const int k = std::min(sc.cycles - 1, 200);
        const nb::FlopReport r = fr.report(sc, k, false);
        const Dist tj = run_model(*v, sc, 20000, 0), tf = run_model(*v, sc, 20000, 1);
        const double gj = static_cast<double>(r.step_jac.flops()) / tj.median() / 1e9;
        const double gf = static_cast<double>(r.step.flops()) / tf.median() / 1e9;
        std::printf("  %s (%s QP):\n", v->name.c_str(), v->qp_method.c_str());
        std::printf("    model step with Jacobians: %lld flops (+ %lld exp/tanh), %s us median -> %.2f GFLOP/s = %.2f x the scalar rate's time\n",
                    r.step_jac.flops(), r.step_jac.transcendental, us(tj.median()).c_str(), gj, peak / gj);
        std::printf("    model step with Jacobians through the Jacobian cache, both blocks hit: %lld flops (+ %lld exp/tanh)\n",
                    r.step_jac_hit.flops(), r.step_jac_hit.transcendental);
        std::printf("    model step (forward only): %lld flops (+ %lld exp/tanh), %s us median -> %.2f GFLOP/s\n", r.step.flops(),
                    r.step.transcendental, us(tf.median()).c_str(), gf);
        std::printf("    one full cycle (cycle %d of the scenario): %lld flops (+ %lld exp/tanh, %lld sqrt); its last QP: %lld flops in %d IPM iterations (%lld per iteration)\n",
                    k, r.cycle.flops(), r.cycle.transcendental, r.cycle.sqrt, r.qp.flops(), r.qp_iterations,
                    r.qp_iterations > 0 ? r.qp.flops() / r.qp_iterations : 0LL);
    }
}

// ---------------------------------------------------------------- Google Benchmark

void register_benchmarks() {
    for (const auto& vref : nb::variants()) {
        const nb::Variant* v = &vref;
        const std::string tag = v->name;
        benchmark::RegisterBenchmark(("nmpc_cycle/" + tag).c_str(), [v](benchmark::State& state) {
            auto inst = v->make();
            const nb::Scenario& sc = scenario_for(*v, false);
            int k = 0;
            double lin = 0, qp = 0, it = 0;
            for (auto _ : state) {
                if (k == 0) {
                    state.PauseTiming();
                    inst->reset();
                    state.ResumeTiming();
                }
                benchmark::DoNotOptimize(inst->cycle(sc, k));
                const nb::SolveStats s = inst->stats();
                lin += s.time_linearize;
                qp += s.time_qp;
                it += s.qp_iterations;
                k = (k + 1) % sc.cycles;
            }
            const double n = static_cast<double>(state.iterations());
            state.counters["lin_us"] = lin / n * 1e6;
            state.counters["qp_us"] = qp / n * 1e6;
            state.counters["ipm_it"] = it / n;
        })->Unit(benchmark::kMicrosecond);
        benchmark::RegisterBenchmark(("qp/" + tag).c_str(), [v](benchmark::State& state) {
            auto inst = qp_instance(*v, scenario_for(*v, false), 256);
            size_t j = 0;
            double it = 0;
            for (auto _ : state) {  // the struct in the cache, as in run_qp()
                inst->load_qp_snapshot(j);
                const auto t0 = Clock::now();
                benchmark::DoNotOptimize(inst->solve_loaded_qp());
                state.SetIterationTime(std::chrono::duration<double>(Clock::now() - t0).count());
                it += inst->last_qp_iterations();
                j = (j + 1) % inst->qp_snapshots();
            }
            state.counters["ipm_it"] = it / static_cast<double>(state.iterations());
        })->UseManualTime()->Unit(benchmark::kMicrosecond);
        if (v->N != 3) continue;  // the rest only for the N = 3 variants
        using ModelCall = void (nmpc_bench::Instance::*)(const nmpc_bench::Scenario&, int);
        const std::pair<const char*, ModelCall> model_calls[] = {{"model_step_jac/", &nmpc_bench::Instance::model_step_jac},
                                                                 {"model_step/", &nmpc_bench::Instance::model_step}};
        for (const auto& [label, call] : model_calls)
            benchmark::RegisterBenchmark((label + tag).c_str(), [v, call = call](benchmark::State& state) {
                auto inst = v->make();
                const nb::Scenario& sc = scenario_for(*v, false);
                int k = 0;
                for (auto _ : state) {
                    ((*inst).*call)(sc, k);
                    benchmark::ClobberMemory();
                    k = (k + 1) % sc.cycles;
                }
            })->Unit(benchmark::kMicrosecond);
        // RTI phases, timed by hand (manual time): preparation, feedback, both
        for (int phase = 0; phase < 3; ++phase) {
            static const char* names[] = {"rti_prepare/", "rti_feedback/", "rti_step/"};
            benchmark::RegisterBenchmark((names[phase] + tag).c_str(), [v, phase](benchmark::State& state) {
                auto inst = v->make();
                const nb::Scenario& sc = scenario_for(*v, true);
                int k = 0;
                for (auto _ : state) {
                    if (k == 0) {
                        inst->reset();
                        inst->set_rti(true);
                        inst->rti_feedback(sc, 0);
                        k = 1;
                    }
                    const auto t0 = Clock::now();
                    inst->rti_prepare(sc, k);
                    const auto t1 = Clock::now();
                    inst->rti_feedback(sc, k);
                    const auto t2 = Clock::now();
                    const auto d = phase == 0 ? t1 - t0 : phase == 1 ? t2 - t1 : t2 - t0;
                    state.SetIterationTime(std::chrono::duration<double>(d).count());
                    k = (k + 1) % sc.cycles;
                }
            })->UseManualTime()->Unit(benchmark::kMicrosecond);
        }
    }
}

// Subnormal numbers as zero for the rest of the process: the processor's flush-to-zero mode, which
// float deployments on x86 commonly use; returns false where it is not known how
bool flush_subnormals() {
#if defined(__x86_64__) || defined(__i386__)
    _mm_setcsr(_mm_getcsr() | 0x8040);  // FTZ (bit 15) and DAZ (bit 6)
    return true;
#elif defined(__aarch64__)
    unsigned long fpcr;
    __asm__ volatile("mrs %0, fpcr" : "=r"(fpcr));
    fpcr |= 1UL << 24;  // FZ
    __asm__ volatile("msr fpcr, %0" : : "r"(fpcr));
    return true;
#else
    return false;
#endif
}

// --rt-priority / --mlockall: as a real-time deployment runs the controller (the runtime has the same
// options); on a shared VM they do not remove the hypervisor's share of the tail
void set_realtime(int priority, bool lock) {
    if (priority > 0) {
        sched_param p{};
        p.sched_priority = priority;
        if (sched_setscheduler(0, SCHED_FIFO, &p) != 0) {
            std::fprintf(stderr, "nmpc_bench: --rt-priority %d: SCHED_FIFO not granted: %s\n", priority, std::strerror(errno));
            std::exit(2);
        }
    }
    if (lock && mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
        std::fprintf(stderr, "nmpc_bench: --mlockall: %s\n", std::strerror(errno));
        std::exit(2);
    }
}

void pin_to(int cpu) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0) std::fprintf(stderr, "nmpc_bench: could not pin to CPU %d\n", cpu);
}

}  // namespace

int main(int argc, char** argv) {
    benchmark::Initialize(&argc, argv);
    long latency = 0, scaling = 0;
    bool info = false, kernels = false, smoke = false, gbench = true, ftz = false;
    int cpu = -1, cycles = 2000, rt_priority = 0;
    bool lock_memory = false;
    std::string csv;
    std::vector<std::string> names;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) { std::fprintf(stderr, "nmpc_bench: %s needs a value\n", a.c_str()); std::exit(2); }
            return argv[++i];
        };
        if (a == "--latency") { latency = std::stol(next()); gbench = false; }
        else if (a == "--scaling") { scaling = std::stol(next()); gbench = false; }
        else if (a == "--info") { info = true; gbench = false; }
        else if (a == "--kernels") { kernels = true; gbench = false; }
        else if (a == "--all") { latency = std::stol(next()); scaling = std::max(1000L, latency / 20); info = true; gbench = false; }
        else if (a == "--smoke") { smoke = true; }
        else if (a == "--csv") csv = next();
        else if (a == "--variant") names.push_back(next());
        else if (a == "--cpu") cpu = std::stoi(next());
        else if (a == "--cycles") cycles = std::stoi(next());
        else if (a == "--flush-subnormals") ftz = true;
        else if (a == "--mlockall") lock_memory = true;
        else if (a == "--rt-priority") {
            const std::string t = next();
            char* end = nullptr;
            const long p = std::strtol(t.c_str(), &end, 10);
            if (t.empty() || *end != '\0' || p < 1 || p > 99) {
                std::fprintf(stderr, "nmpc_bench: --rt-priority: expected an integer 1..99, got '%s'\n", t.c_str());
                return 2;
            }
            rt_priority = static_cast<int>(p);
        }
        else if (a == "--help" || a == "-h") {
            std::printf("see the comment at the top of tests/bench/nmpc_bench.cpp and docs/performance.md\n");
            return 0;
        } else {
            std::fprintf(stderr, "nmpc_bench: unknown option %s\n", a.c_str());
            return 2;
        }
    }
    if (cpu < 0) cpu = static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN)) - 1;
    pin_to(cpu);
    set_realtime(rt_priority, lock_memory);
    if (smoke) {
        latency = 2000;
        scaling = 100;
        info = true;
        kernels = true;
        cycles = std::min(cycles, 300);
    }
    const nb::Variant* primary = find_variant(kPrimary);
    if (!primary) { std::fprintf(stderr, "nmpc_bench: variant %s not compiled in\n", kPrimary); return 2; }
    const SpecInfo si = read_spec_info(NMPCGEN_BENCH_SPEC);
    nb::Scenario sc = record_scenario(*primary, si, cycles, g_seed, false);
    nb::Scenario sc_rti = record_scenario(*primary, si, cycles, g_seed, true);
    g_scenario = &sc;
    g_rti_scenario = &sc_rti;
    std::printf("nmpc_bench: scenarios of %d closed-loop cycles recorded with %s (%s), one closed by SQP solves, one by RTI\n",
                sc.cycles, kPrimary, NMPCGEN_BENCH_SPEC);
    if (ftz && !flush_subnormals()) {
        std::fprintf(stderr, "nmpc_bench: --flush-subnormals: not known how on this processor\n");
        return 2;
    }
    std::printf("nmpc_bench: subnormal numbers %s\n", ftz ? "flushed to zero (--flush-subnormals)" : "as IEEE 754 (the default)");
    if (info) info_report(true);
    if (kernels) kernels_report();
    if (latency > 0) latency_report(latency, names);
    if (scaling > 0) scaling_report(scaling, csv);
    if (gbench || smoke) {
        register_benchmarks();
        benchmark::RunSpecifiedBenchmarks();
        benchmark::Shutdown();
    }
    return 0;
}
