// The generated solvers compiled into nmpc_bench, one adapter each (bench_adapter.cpp.in), behind one
// interface in double precision, so that the benchmark code does not depend on a name prefix.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace nmpc_bench {

// A recorded closed loop (docs/performance.md): per cycle k, the observer memory before the update of
// cycle k, the update's data (input applied in cycle k-1, measurement of cycle k-1) and cycle k's
// output reference (all stages). Sizes nx, ny, nu of the HCCI structure, shared by every variant.
struct Scenario {
    int nx = 0, ny = 0, nu = 0, cycles = 0;
    std::vector<double> obs_x, obs_y_prev;  // cycles x nx, cycles x ny
    std::vector<double> u_obs, y_obs;       // cycles x nu, cycles x ny (u_obs is also z0's u_prev)
    std::vector<double> ref;                // cycles x ny
    const double* x(int k) const { return &obs_x[static_cast<size_t>(k) * nx]; }
    const double* y_prev(int k) const { return &obs_y_prev[static_cast<size_t>(k) * ny]; }
    const double* u(int k) const { return &u_obs[static_cast<size_t>(k) * nu]; }
    const double* y(int k) const { return &y_obs[static_cast<size_t>(k) * ny]; }
    const double* r(int k) const { return &ref[static_cast<size_t>(k) * ny]; }
};

struct SolveStats {
    int status = 0, sqp_iterations = 0, qp_iterations = 0, qp_iterations_max = 0, line_search_steps = 0;
    double time_total = 0, time_linearize = 0, time_qp = 0, time_line_search = 0, time_feedback = 0;
};

// One solver instance (the generated struct lives inside, on the heap of the benchmark).
class Instance {
public:
    virtual ~Instance() = default;
    virtual void reset() = 0;                       // <name>_solver_init; RTI off
    virtual void set_rti(bool on) = 0;
    // full cycle k: observer update, set z0 and the references, solve; returns the status
    virtual int cycle(const Scenario& s, int k) = 0;
    // RTI: references of cycle k and prepare() (before the measurement) / observer update, z0, feedback()
    virtual int rti_prepare(const Scenario& s, int k) = 0;
    virtual int rti_feedback(const Scenario& s, int k) = 0;
    virtual SolveStats stats() const = 0;
    virtual void control(double* u0) const = 0;
    // a copy of the QP of the last linearisation (data part), for the QP-only benchmark
    virtual void snapshot_qp() = 0;
    virtual size_t qp_snapshots() const = 0;
    virtual int solve_qp_snapshot(size_t j) = 0;  // solves snapshot j where it lies; returns the QP status
    // copies snapshot j into one working QP struct (untimed), which solve_loaded_qp() then solves: the
    // struct is in the cache, as the solver's own QP is after build_qp() wrote it
    virtual void load_qp_snapshot(size_t j) = 0;
    virtual int solve_loaded_qp() = 0;
    virtual int last_qp_iterations() const = 0;
    // the model with Jacobians / forward only, at observer point k of the scenario (v from u_obs, y_prev)
    virtual void model_step_jac(const Scenario& s, int k) = 0;
    virtual void model_step_jac_cached(const Scenario& s, int k) = 0;  // through the instance's own model cache
    // (lookups, hits) of the solver's Jacobian cache since the last reset(), and of the instance's model cache
    virtual std::pair<unsigned long, unsigned long> solver_cache_counts() const = 0;
    virtual std::pair<unsigned long, unsigned long> model_cache_counts() const = 0;
    virtual void model_step(const Scenario& s, int k) = 0;
    virtual void model_observe(const Scenario& s, int k) = 0;  // the observer update alone
    // the network itself as the plant of the recording: x and y_prev of the plant, one step
    virtual void plant_init(double* x, double* y_prev) const = 0;
    virtual void plant_step(double* x, double* y_prev, const double* u, double* y) const = 0;
    // default output references (stage 0) and the input bounds of the spec
    virtual void defaults(double* y_ref, double* u_lower, double* u_upper) const = 0;
};

struct Variant {
    std::string name;       // the spec's name (C prefix)
    std::string qp_method;  // the method the generator chose ("riccati" / "condensed")
    std::string spec;       // the spec it was generated from
    bool own_loop = false;  // another network than HCCI's: its scenarios are recorded with itself
    int N = 0, nz = 0, nu = 0, ng = 0, nx = 0, ny = 0;
    bool is_float = false;
    size_t solver_bytes = 0, qp_bytes = 0;
    std::vector<std::string> objects;  // object files of the generated library (for size and .su/.ci)
    std::function<std::unique_ptr<Instance>()> make;
};

inline std::vector<Variant>& variants() {
    static std::vector<Variant> v;
    return v;
}

// Operation counts (flop_count.hpp): +, -, *, / each one operation; sqrt and exp/tanh/log1p apart.
struct OpCounts {
    long long add = 0, mul = 0, div = 0, sqrt = 0, transcendental = 0, compare = 0;
    long long flops() const { return add + mul + div; }
};

// One of the QP method's kernels (tests/bench/kernel_hooks.c) on the QP of the report: its operation
// count, its median time (the timed C copy, compiled as the generated C), the bytes of its operands and
// the stages it covers (0: not per stage)
struct KernelRow {
    std::string name;
    OpCounts ops;
    double seconds = 0;
    long bytes = 0;
    int stages = 0;
};

// of one model step with Jacobians, one forward step, one full cycle (observer update + solve) and that
// cycle's last QP alone, at cycle k of the scenario (cycles 0..k run before, as in the timed loop)
struct FlopReport {
    OpCounts step_jac, step, cycle, qp;
    OpCounts step_jac_hit;  // step_jac_cached when both blocks hit (the same point a second time)
    int qp_iterations = 0;
    std::vector<KernelRow> kernels;  // filled when asked for (nmpc_bench --kernels)
};

struct FlopReporter {
    std::string name;  // the variant counted
    // kernels: also count and time the QP method's kernels (FlopReport::kernels)
    std::function<FlopReport(const Scenario&, int, bool kernels)> report;
};

inline std::vector<FlopReporter>& flop_reporters() {
    static std::vector<FlopReporter> v;
    return v;
}

}  // namespace nmpc_bench
