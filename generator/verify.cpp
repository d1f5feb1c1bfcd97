#include "verify.hpp"

#include "emit_solver.hpp"

#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <stdexcept>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include "emit_model.hpp"
#include "model_ir.hpp"
#include "output_folder.hpp"
#include "pipeline.hpp"
#include "reference_model.hpp"
#include "reference_solver.hpp"

#include <unsupported/Eigen/AutoDiff>

namespace nmpcgen {
namespace {

namespace fs = std::filesystem;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// The compiled driver as a child process, spoken to line by line.
class Driver {
public:
    explicit Driver(const std::string& exe) {
        int to_child[2], from_child[2];
        if (pipe(to_child) != 0 || pipe(from_child) != 0) throw std::runtime_error("pipe failed");
        pid_ = fork();
        if (pid_ < 0) throw std::runtime_error("fork failed");
        if (pid_ == 0) {
            dup2(to_child[0], 0);
            dup2(from_child[1], 1);
            close(to_child[1]);
            close(from_child[0]);
            execl(exe.c_str(), exe.c_str(), static_cast<char*>(nullptr));
            _exit(127);
        }
        close(to_child[0]);
        close(from_child[1]);
        // not inherited by later drivers: a child that held another's stdin open would never see EOF
        fcntl(to_child[1], F_SETFD, FD_CLOEXEC);
        fcntl(from_child[0], F_SETFD, FD_CLOEXEC);
        out_ = fdopen(to_child[1], "w");
        in_ = fdopen(from_child[0], "r");
    }
    ~Driver() {
        if (out_) fclose(out_);
        if (in_) fclose(in_);
        int st;
        waitpid(pid_, &st, 0);
    }
    std::vector<double> ask(const std::string& line) {
        fputs(line.c_str(), out_);
        fputc('\n', out_);
        fflush(out_);
        char* buf = nullptr;
        size_t cap = 0;
        if (getline(&buf, &cap, in_) < 0) {
            free(buf);
            throw std::runtime_error("the generated driver stopped answering");
        }
        std::istringstream ss(buf);
        free(buf);
        std::vector<double> v;
        std::string tok;
        while (ss >> tok) v.push_back(tok == "ok" ? 0.0 : std::strtod(tok.c_str(), nullptr));
        return v;
    }

private:
    pid_t pid_ = -1;
    FILE* out_ = nullptr;
    FILE* in_ = nullptr;
};

struct Deviation {
    double abs = 0, rel = 0, tol = 0;
    long count = 0;
    bool informative = false;  // reported, not judged
    void add(double a, double b) {
        const double d = std::abs(a - b);
        if (!(d == d)) { abs = rel = INFINITY; ++count; return; }
        abs = std::max(abs, d);
        rel = std::max(rel, d / std::max(1.0, std::abs(b)));
        ++count;
    }
    void add(const VectorXd& a, const VectorXd& b) { for (Eigen::Index i = 0; i < a.size(); ++i) add(a(i), b(i)); }
    bool pass() const { return informative || rel <= tol; }
};

struct Out {
    std::ostringstream s;
    template <class T> Out& operator<<(const T& x) { s << x; return *this; }
    Out& vec(const VectorXd& v) { for (Eigen::Index i = 0; i < v.size(); ++i) s << ' ' << fmt(v(i)); return *this; }
    Out& mat(const MatrixXd& m) { for (Eigen::Index i = 0; i < m.rows(); ++i) for (Eigen::Index j = 0; j < m.cols(); ++j) s << ' ' << fmt(m(i, j)); return *this; }
    static std::string fmt(double x) { char b[40]; std::snprintf(b, sizeof b, "%.17g", x); return b; }
    std::string str() const { return s.str(); }
};

VectorXd take(const std::vector<double>& v, size_t& pos, int n) {
    VectorXd x(n);
    for (int i = 0; i < n; ++i) x(i) = pos < v.size() ? v[pos++] : NAN;
    return x;
}

// A warmed-up observer: 15 cycles of the model on random inputs inside the middle 60 % of their ranges,
// from the state x and the outputs yprev given; leaves the state, the last outputs and the last inputs in
// x, yprev and u.
void warm_up_observer(const ReferenceModel& model, const Mpc& mpc, std::mt19937& rng, VectorXd& x, VectorXd& yprev,
                      VectorXd& u) {
    std::uniform_real_distribution<double> U01(0, 1);
    for (int c = 0; c < 15; ++c) {
        for (const MpcInput& mi : mpc.inputs) u(mi.index) = mi.lower + (mi.upper - mi.lower) * (0.2 + 0.6 * U01(rng));
        VectorXd xn, y;
        model.step<double>(x, model.network_input(u, yprev), xn, y);
        x = xn;
        yprev = y;
    }
}

std::string qp_command(const RefQp& q) {
    Out o;
    o << "Q";
    for (int i = 0; i < q.N; ++i) o.mat(q.A[i]);
    for (int i = 0; i < q.N; ++i) o.mat(q.B[i]);
    for (int i = 0; i < q.N; ++i) o.vec(q.b[i]);
    for (int i = 0; i < q.N; ++i) o.mat(q.Q[i]);
    o.mat(q.Q_N);
    for (int i = 0; i < q.N; ++i) o.mat(q.S[i]);
    for (int i = 0; i < q.N; ++i) o.mat(q.R[i]);
    for (int i = 0; i < q.N; ++i) o.vec(q.q[i]);
    o.vec(q.q_N);
    for (int i = 0; i < q.N; ++i) o.vec(q.r[i]);
    for (int i = 0; i < q.N; ++i) o.mat(q.C[i]);
    for (int i = 0; i < q.N; ++i) o.mat(q.D[i]);
    auto finite_or_zero = [](const VectorXd& v) { return VectorXd(v.unaryExpr([](double x) { return std::isfinite(x) ? x : 0.0; })); };
    for (int i = 0; i < q.N; ++i) o.vec(finite_or_zero(q.lg[i]));
    for (int i = 0; i < q.N; ++i) o.vec(finite_or_zero(q.ug[i]));
    for (const auto* flags : {&q.has_lower, &q.has_upper, &q.soft})
        for (int i = 0; i < q.N; ++i) for (int j = 0; j < q.ng; ++j) o << ' ' << ((*flags)[i][j] ? 1 : 0);
    for (const auto* pen : {&q.zl, &q.zu, &q.Zl, &q.Zu})
        for (int i = 0; i < q.N; ++i) o.vec((*pen)[i]);
    o.vec(q.dz0);
    return o.str();
}

// Physical inputs inside the hardware bounds, as a test bench would apply them.
struct Scenario {
    VectorXd x, y_prev, u_prev;
    MatrixXd ref;  // (N+1) x NY
};


// The converged-OCP check (nmpcgen verify --ocp K; docs/formulation.md, "Globalisation"): the generated
// solver of every QP method, in converged mode (50 SQP iterations, merit backtracking, a cold start),
// from K states, against the reference solver run to convergence from several starts. Half the states are
// a warmed-up observer with references inside and beyond the output ranges, half adversarial: random
// LSTM states, inputs at their bounds, random output history, reference steps. Per solve it asserts:
//   - status not MINSTEP, and not QP_FAILURE / NAN_DETECTED / INFEASIBLE unless every reference start
//     failed too (MAXITER is counted and judged by its objective);
//   - the plan inside its input and rate bounds exactly, in the spec's precision;
//   - hard output rows violated by at most the reference's best plan's violation + 1e-6 (float 1e-4);
//   - the objective J + soft penalties of the plan (the reference evaluates it in double) at most
//     1 % + 1e-8 (float 1e-5) x (1 + best) above the best reference objective, unless the reference
//     started from the generated plan stays within 1 % of it: another local minimum (counted).
// The reference runs 200 SQP iterations with 30 line-search trials from the hold plan and from a random
// plan (the generated plan's local-minimum test is a third start).
int run_ocp_check(const Spec& spec, const VerifyOptions& opt) {
    const bool is_float = spec.precision == Precision::Float;
    const TemporaryFolder work_folder((fs::temp_directory_path() / "nmpcgen_verify_ocp_").string());
    if (work_folder.path().empty()) {
        std::cerr << "verify: cannot create a temporary folder: " << work_folder.error() << "\n";
        return 2;
    }
    const fs::path& work = work_folder.path();
    using QM = SolverOptions::QpMethod;
    const std::pair<QM, const char*> methods[] = {{QM::Riccati, "riccati"}, {QM::Condensed, "condensed"}, {QM::ActiveSet, "active_set"}};
    std::vector<std::unique_ptr<Driver>> drivers;
    for (const auto& [m, mname] : methods) {
        Spec s2 = spec;
        s2.mpc->solver.qp_method = m;
        const fs::path dir = work / mname;
        fs::create_directories(dir);
        for (const auto& [name, text] : generate_files(s2)) std::ofstream(dir / name, std::ios::binary) << text;
        const ModelIR ir = build_model_ir(s2);
        kainjow::mustache::data d = common_data(ir, EmitInfo{kGeneratorVersion, s2.hash});
        std::ofstream(dir / "verify_driver.c") << render_template("verify_driver.c.mustache", d);
        // -O0: this check runs on hundreds of specs; IEEE arithmetic gives the same numbers at any level
        std::string cmd = opt.c_compiler + " -std=c99 -O0 -o " + (dir / "driver").string() + " " + (dir / "verify_driver.c").string();
        for (const std::string& f : compiled_sources(s2.name, true)) cmd += " " + (dir / f).string();
        cmd += " -lm 2>&1";
        if (std::system(cmd.c_str()) != 0) {
            std::cerr << "verify: the generated sources (" << mname << ") do not compile with " << opt.c_compiler << "\n";
            return 2;
        }
        drivers.push_back(std::make_unique<Driver>((dir / "driver").string()));
    }
    ReferenceModel model(spec);
    ReferenceSolver ref(spec);
    const int NX = model.nx(), NY = model.ny(), NU = model.nu(), N = ref.N();
    const Mpc& mpc = *spec.mpc;
    std::mt19937 rng(opt.seed);
    std::uniform_real_distribution<double> U01(0, 1);
    auto fl = [&](double x) { return is_float ? static_cast<double>(static_cast<float>(x)) : x; };
    const double tol_hard = is_float ? 1e-4 : 1e-6, tol_abs = is_float ? 1e-5 : 1e-8;
    int n_solves = 0, n_success = 0, n_maxiter = 0, n_minstep = 0, n_failed = 0, n_bad = 0, n_other_min = 0, n_ref_failed = 0;
    double worst_excess = -INFINITY;
    for (int k = 0; k < opt.ocp_states; ++k) {
        Scenario sc;
        VectorXd x = VectorXd::Zero(NX), yprev = Eigen::Map<const VectorXd>(spec.output_scaling.offset.data(), NY), u(NU);
        if (k % 2 == 0) {
            warm_up_observer(model, mpc, rng, x, yprev, u);
        } else {  // adversarial: random LSTM state and output history, inputs at a bound or anywhere
            for (int i = 0; i < NX; ++i) x(i) = 1.8 * U01(rng) - 0.9;
            for (int o = 0; o < NY; ++o) yprev(o) = spec.outputs[o].min + (spec.outputs[o].max - spec.outputs[o].min) * U01(rng);
            for (const MpcInput& mi : mpc.inputs) {
                const double r = U01(rng);
                u(mi.index) = r < 0.35 ? mi.lower : r > 0.65 ? mi.upper : mi.lower + (mi.upper - mi.lower) * U01(rng);
            }
        }
        for (int i = 0; i < NU; ++i) u(i) = fl(u(i));
        sc.x = x;
        sc.y_prev = yprev;
        sc.u_prev = u;
        sc.ref = MatrixXd::Zero(N + 1, NY);
        for (int o = 0; o < NY; ++o) {
            const double lo = spec.outputs[o].min, hi = spec.outputs[o].max;
            const double beyond = (k % 3 == 2) ? 0.5 * (hi - lo) : 0.0;
            const double r = lo - beyond + (hi - lo + 2 * beyond) * U01(rng);
            const double r2 = lo + (hi - lo) * U01(rng);
            for (int i = 0; i <= N; ++i) sc.ref(i, o) = (k % 4 == 1 && i > N / 2) ? r2 : r;  // some reference steps
        }
        Out st;
        st.vec(sc.x).vec(sc.y_prev).vec(sc.u_prev).mat(sc.ref);
        auto setup = [&](ReferenceSolver& r) {
            r.options.max_sqp_iterations = 200;
            r.options.qp_max_iterations = std::max(200, r.options.qp_max_iterations);
            r.options.globalization = SolverOptions::Globalization::MeritBacktracking;
            r.options.max_line_search_steps = 30;
            r.options.mode = SolverOptions::Mode::Sqp;
            r.set_initial_state(sc.x, sc.y_prev, sc.u_prev);
            for (int i = 0; i <= N; ++i) r.set_reference(i, sc.ref.row(i).transpose());
        };
        // the objective and the hard output rows' violation of a plan, by the reference in double
        auto judge = [&](const MatrixXd& plan, double& obj, double& viol) {
            ReferenceSolver r(spec);
            setup(r);
            const MatrixXd dU = r.plan_to_du(plan, sc.u_prev);
            MatrixXd Z, Y;
            r.simulate(r.z0(), dU, Z, Y);
            obj = r.cost(dU, Z) + r.soft_penalty(dU, Z);
            viol = r.max_hard_violation(dU, Z);
        };
        // from a plan (solve() starts from the shifted previous plan: adopt it one stage later)
        auto ref_from = [&](const MatrixXd* plan) {
            ReferenceSolver r(spec);
            setup(r);
            if (plan) {
                MatrixXd pre(N, NU);
                for (int i = 0; i < N; ++i) pre.row(i) = plan->row(i > 0 ? i - 1 : 0);
                r.adopt_plan(pre);
            }
            return r.solve();
        };
        double best = INFINITY, best_viol = INFINITY;
        bool ref_ok = false;
        {
            MatrixXd rnd(N, NU);
            for (int i = 0; i < N; ++i)
                for (const MpcInput& mi : mpc.inputs) rnd(i, mi.index) = mi.lower + (mi.upper - mi.lower) * U01(rng);
            for (const MatrixXd* start : {static_cast<const MatrixXd*>(nullptr), static_cast<const MatrixXd*>(&rnd)}) {
                const RefResult rr = ref_from(start);
                if (rr.status == RefStatus::QpFailure || rr.status == RefStatus::NanDetected || rr.status == RefStatus::Infeasible) continue;
                double o, v;
                judge(rr.u, o, v);
                ref_ok = true;
                if (v < best_viol - tol_hard || (v <= best_viol + tol_hard && o < best)) {
                    best = o;
                    best_viol = v;
                }
            }
        }
        if (!ref_ok) ++n_ref_failed;
        for (size_t m = 0; m < drivers.size(); ++m) {
            drivers[m]->ask("R");
            const auto a = drivers[m]->ask("S 50 1" + st.str());
            size_t pos = 5;
            MatrixXd plan(N, NU);
            for (int i = 0; i < N; ++i) plan.row(i) = take(a, pos, NU).transpose();
            const int status = a.empty() ? -1 : static_cast<int>(a[0]);
            ++n_solves;
            std::string why;
            if (status == 0) ++n_success;
            else if (status == 2) ++n_maxiter;
            else if (status == 3) { ++n_minstep; why = "MINSTEP"; }
            else { ++n_failed; if (ref_ok) why = "status " + std::to_string(status); }
            // input and rate bounds, exactly in the spec's precision
            for (int i = 0; i < N; ++i)
                for (const MpcInput& mi : mpc.inputs) {
                    const int j = mi.index;
                    const double v = plan(i, j), prev = i == 0 ? sc.u_prev(j) : plan(i - 1, j);
                    const double d = is_float ? static_cast<double>(static_cast<float>(v) - static_cast<float>(prev)) : v - prev;
                    if (!(v >= fl(mi.lower) && v <= fl(mi.upper))) why += " input bound";
                    char buf[160];
                    if ((mi.rate_lower && !(d >= fl(*mi.rate_lower))) || (mi.rate_upper && !(d <= fl(*mi.rate_upper)))) {
                        std::snprintf(buf, sizeof buf, " rate bound (stage %d input %d: %.9g - %.9g = %.9g, bounds %.9g %.9g)", i, j, v, prev, d,
                                      mi.rate_lower ? fl(*mi.rate_lower) : -INFINITY, mi.rate_upper ? fl(*mi.rate_upper) : INFINITY);
                        why += buf;
                    }
                }
            double obj = NAN, viol = NAN;
            judge(plan, obj, viol);
            if (ref_ok && status != 1 && status != 4 && status != 7) {
                if (!(viol <= best_viol + tol_hard)) why += " hard rows";
                const double excess = (obj - best) / (1 + std::abs(best));
                const bool above = !(obj <= best * 1.01 + tol_abs * (1 + std::abs(best)));
                bool other_min = false;
                if (above) {
                    const RefResult rr = ref_from(&plan);
                    double o2, v2;
                    judge(rr.u, o2, v2);
                    other_min = o2 >= obj / 1.01 - tol_abs * (1 + std::abs(obj));
                    if (other_min) ++n_other_min;
                    else why += " objective";
                } else {
                    worst_excess = std::max(worst_excess, excess);
                }
                if (opt.verbose || !why.empty())
                    std::printf("state %d %s: status %d after %g iterations, objective %.9g (reference best %.9g), hard rows %.2e (%.2e)%s%s\n",
                                k, methods[m].second, status, a.size() > 1 ? a[1] : -1.0, obj, best, viol, best_viol,
                                other_min ? ", another local minimum" : "", why.empty() ? "" : (": FAIL" + why).c_str());
            } else if (!why.empty()) {
                std::printf("state %d %s: status %d: FAIL%s\n", k, methods[m].second, status, why.c_str());
            }
            if (!why.empty()) ++n_bad;
        }
    }
    std::printf("ocp: %d solves (%d states x %zu QP methods, 50 iterations): SUCCESS %d, MAXITER %d, MINSTEP %d, failed %d; "
                "other local minima %d; largest objective excess over the reference %.3e (relative to 1 + |best|); "
                "reference failed at %d states\n",
                n_solves, opt.ocp_states, drivers.size(), n_success, n_maxiter, n_minstep, n_failed, n_other_min,
                worst_excess, n_ref_failed);
    if (n_bad == 0) std::printf("verify: PASS\n");
    else std::printf("verify: FAIL ocp (%d solves)\n", n_bad);
    return n_bad == 0 ? 0 : 1;
}

}  // namespace

int run_verify(const VerifyOptions& opt) {
    Diagnostics diag;
    auto loaded = load_spec(opt.spec_path, diag);
    if (!loaded) {
        for (const auto& e : diag.items()) std::cerr << opt.spec_path << ": error: " << e.text() << "\n";
        return 1;
    }
    const Spec& spec = *loaded;
    const bool has_mpc = spec.mpc.has_value();
    if (opt.ocp_states > 0) {
        if (!has_mpc) {
            std::cerr << "verify: --ocp needs an mpc section\n";
            return 1;
        }
        return run_ocp_check(spec, opt);
    }
    const bool is_float = spec.precision == Precision::Float;

    // 1. sources: the given folder (checked against a fresh generation) or a fresh generation, copied
    //    into a new folder of our own that is removed on every way out
    std::error_code ec;
    if (!opt.generated_dir.empty() && !fs::is_directory(opt.generated_dir, ec)) {
        std::cerr << "verify: --generated \"" << opt.generated_dir << "\" is not a folder"
                  << (fs::exists(opt.generated_dir, ec) ? "" : " (it does not exist)") << "\n";
        return 2;
    }
    const TemporaryFolder work_folder((fs::temp_directory_path() / "nmpcgen_verify_").string());
    if (work_folder.path().empty()) {
        std::cerr << "verify: cannot create a temporary folder in " << fs::temp_directory_path() << ": " << work_folder.error() << "\n";
        return 2;
    }
    const fs::path& work = work_folder.path();
    const FileSet fresh = generate_files(spec);
    if (!opt.generated_dir.empty()) {
        for (const auto& [name, text] : fresh) {
            std::ifstream f(fs::path(opt.generated_dir) / name, std::ios::binary);
            std::stringstream ss;
            ss << f.rdbuf();
            if (!f || ss.str() != text) {
                std::cout << "note: " << (fs::path(opt.generated_dir) / name).string()
                          << (f ? " differs from what this spec generates now" : " is missing")
                          << "; verifying the folder as it is\n";
                break;
            }
        }
        for (const auto& e : fs::directory_iterator(opt.generated_dir))
            if (e.path().extension() == ".c" || e.path().extension() == ".h") fs::copy_file(e.path(), work / e.path().filename());
    } else {
        for (const auto& [name, text] : fresh) std::ofstream(work / name, std::ios::binary) << text;
    }
    {
        const ModelIR ir = build_model_ir(spec);
        kainjow::mustache::data d = common_data(ir, EmitInfo{kGeneratorVersion, spec.hash});
        std::string driver = render_template("verify_driver.c.mustache", d);
        if (!has_mpc) {
            std::cout << "verify: the spec has no mpc section; checking the model only\n";
        }
        std::ofstream(work / "verify_driver.c") << driver;
    }
    // the folder's compiled sources (they include the algorithm sources) and the driver
    std::string cmd = opt.c_compiler + " -std=c99 -O2 -o " + (work / "driver").string() + " " + (work / "verify_driver.c").string();
    for (const std::string& f : compiled_sources(spec.name, has_mpc)) cmd += " " + (work / f).string();
    cmd += " -lm 2>&1";
    if (!has_mpc) {
        std::cerr << "verify: model-only specs are verified by the test suite; this command needs an mpc section\n";
        return 1;
    }
    if (std::system(cmd.c_str()) != 0) {
        std::cerr << "verify: the generated sources do not compile with " << opt.c_compiler << "\n";
        return 2;
    }

    ReferenceModel model(spec);
    ReferenceSolver ref(spec);
    Driver drv((work / "driver").string());
    const int NX = model.nx(), NV = model.nv(), NY = model.ny(), NU = model.nu(), N = ref.N();
    std::mt19937 rng(opt.seed);
    std::uniform_real_distribution<double> U01(0, 1);

    // tolerances, relative to max(1, |reference|); float code is checked to single-precision levels
    const double tol_model = is_float ? 1e-4 : 1e-10;
    // QPs are solved to 1e-10 (float: 1e-5) in the residuals; solutions then agree to the residual times
    // the KKT condition number, up to ~1e5 for N = 30: 1e-5 (float 1e-2). SQP iterates use the spec's QP
    // tolerance; the same argument gives 1e5 x qp_tolerance, at least 1e-6.
    // float: data rounded to 6e-8 and residuals of 1e-5, times condition numbers up to ~1e3-1e4: 5e-2
    const double tol_qp = is_float ? 5e-2 : 1e-5;
    const double tol_sqp = is_float ? 1e-2 : std::max(1e-6, 1e5 * spec.mpc->solver.qp_tolerance);
    std::map<std::string, Deviation> dev;
    const char* order[] = {"test vectors", "model outputs", "Jacobians", "QP solutions", "SQP iterates",
                           "first control (SQP)", "first control (closed loop)", "first control (RTI)", "first control (RTI after a solve)",
                           "RTI closed loop",
                           "fixed-iteration vs converged u0"};
    dev["test vectors"].tol = tol_model;
    dev["model outputs"].tol = tol_model;
    dev["Jacobians"].tol = tol_model;
    dev["QP solutions"].tol = tol_qp;
    dev["SQP iterates"].tol = tol_sqp;
    dev["first control (SQP)"].tol = tol_sqp;
    // In the closed loop each solve starts from the previous plan, so differences carry over, and the
    // convergence test and the line search take yes/no decisions at thresholds: solutions that agree to
    // the NLP tolerance (1e-6 in stationarity, curvature ~1e-2) can differ by ~1e-4 of the input range.
    // Measured on HCCI at the cycle after a reference step, where 3 SQP iterations do not converge:
    // 9.2e-5 for both interior-point methods, 1.06e-4 for the active set (its QP solutions are exact,
    // the reference's interior point stops at the QP tolerance): 2e-4.
    dev["first control (closed loop)"].tol = is_float ? 1e-2 : 2e-4;
    dev["first control (RTI)"].tol = tol_sqp;
    // after a solve: the advanced-step iterations are SQP iterations, judged as those
    dev["first control (RTI after a solve)"].tol = tol_sqp;
    dev["fixed-iteration vs converged u0"].informative = true;
    // RTI takes full steps without globalisation: in a closed loop its plan is a dynamical system of its
    // own, and on ReLU networks differences of 1e-12 can grow cycle by cycle; shown, not judged
    dev["RTI closed loop"].informative = true;
    // (every reference solver below gets at least 200 interior-point iterations per QP: it is the judge,
    // so it must not fail where the generated solver, bounded by the spec's limit, succeeds)

    // -- test vectors through the generated model
    for (const TestVector& tv : spec.test_vectors) {
        VectorXd x = tv.initial_state.empty() ? VectorXd::Zero(NX) : VectorXd(Eigen::Map<const VectorXd>(tv.initial_state.data(), NX));
        for (size_t k = 0; k < tv.inputs.size(); ++k) {
            Out o;
            o << "M";
            o.vec(x).vec(Eigen::Map<const VectorXd>(tv.inputs[k].data(), NV));
            const auto a = drv.ask(o.str());
            size_t pos = 0;
            x = take(a, pos, NX);
            dev["test vectors"].add(take(a, pos, NY), Eigen::Map<const VectorXd>(tv.outputs[k].data(), NY));
        }
    }
    if (spec.test_vectors.empty()) dev["test vectors"].informative = true;

    // -- model and Jacobians at random points
    using AD = Eigen::AutoDiffScalar<VectorXd>;
    for (int t = 0; t < 200; ++t) {
        VectorXd x(NX), v(NV);
        for (int i = 0; i < NX; ++i) x(i) = 1.8 * U01(rng) - 0.9;
        for (int i = 0; i < NV; ++i) v(i) = spec.input_scaling.offset[i] + spec.input_scaling.scale[i] * (4 * U01(rng) - 2);
        Out o;
        o << "M";
        o.vec(x).vec(v);
        const auto a = drv.ask(o.str());
        size_t pos = 0;
        VectorXd xn_r, y_r;
        model.step<double>(x, v, xn_r, y_r);
        dev["model outputs"].add(take(a, pos, NX), xn_r);
        dev["model outputs"].add(take(a, pos, NY), y_r);
        VecX<AD> xa(NX), va(NV), xn, y;
        for (int i = 0; i < NX; ++i) xa(i) = AD(x(i), NX + NV, i);
        for (int i = 0; i < NV; ++i) va(i) = AD(v(i), NX + NV, NX + i);
        model.step<AD>(xa, va, xn, y);
        auto grad = [&](const AD& s) { return s.derivatives().size() ? VectorXd(s.derivatives()) : VectorXd(VectorXd::Zero(NX + NV)); };
        for (int i = 0; i < NX; ++i) dev["Jacobians"].add(take(a, pos, NX), grad(xn(i)).head(NX));
        for (int i = 0; i < NX; ++i) dev["Jacobians"].add(take(a, pos, NV), grad(xn(i)).tail(NV));
        for (int i = 0; i < NY; ++i) dev["Jacobians"].add(take(a, pos, NX), grad(y(i)).head(NX));
        for (int i = 0; i < NY; ++i) dev["Jacobians"].add(take(a, pos, NV), grad(y(i)).tail(NV));
    }

    // -- scenarios: observer warmed up on random admissible inputs; references inside, and some beyond,
    //    the output bounds so that input and output constraints become active
    const Mpc& mpc = *spec.mpc;
    auto random_scenario = [&](int k) {
        Scenario sc;
        VectorXd x = VectorXd::Zero(NX), yprev = Eigen::Map<const VectorXd>(spec.output_scaling.offset.data(), NY), u(NU);
        warm_up_observer(model, mpc, rng, x, yprev, u);
        sc.x = x;
        sc.y_prev = yprev;
        sc.u_prev = u;
        sc.ref = MatrixXd::Zero(N + 1, NY);
        for (int o = 0; o < NY; ++o) {
            const double lo = spec.outputs[o].min, hi = spec.outputs[o].max;
            const double beyond = (k % 3 == 2) ? 0.5 * (hi - lo) : 0.0;  // every third: beyond the range
            const double r = lo - beyond + (hi - lo + 2 * beyond) * U01(rng);
            for (int i = 0; i <= N; ++i) sc.ref(i, o) = (o % 2 == 0 && k % 2 == 0 && i > N / 2) ? lo + (hi - lo) * U01(rng) : r;
        }
        return sc;
    };
    auto state_text = [&](const Scenario& sc) {
        Out o;
        o.vec(sc.x).vec(sc.y_prev).vec(sc.u_prev).mat(sc.ref);
        return o.str();
    };
    auto set_ref = [&](ReferenceSolver& r, const Scenario& sc) {
        r.set_initial_state(sc.x, sc.y_prev, sc.u_prev);
        for (int i = 0; i <= N; ++i) r.set_reference(i, sc.ref.row(i).transpose());
    };
    const SolverOptions base = ref.options;
    const int K = base.max_sqp_iterations;
    const int ls = base.globalization == SolverOptions::Globalization::MeritBacktracking ? 1 : 0;
    auto plan_of = [&](const std::vector<double>& a, size_t& pos) {
        MatrixXd u(N, NU);
        for (int i = 0; i < N; ++i) u.row(i) = take(a, pos, NU).transpose();
        return u;
    };
    auto scale_u = [&](const MatrixXd& u) {  // normalised so that all inputs weigh alike in the table
        MatrixXd s = u;
        for (const MpcInput& mi : mpc.inputs) s.col(mi.index) /= std::max(1e-12, mi.upper - mi.lower);
        return s;
    };
    int minstep_mismatch = 0, reference_failures = 0;
    for (int k = 0; k < opt.scenarios; ++k) {
        const Scenario sc = random_scenario(k);
        // QP at the start iterate (hold the last input)
        {
            ReferenceSolver r(spec);
            r.options.qp_max_iterations = std::max(200, r.options.qp_max_iterations);  // the reference may take its time
            set_ref(r, sc);
            MatrixXd dU = MatrixXd::Zero(N, NU), Z, Y;
            r.simulate(r.z0(), dU, Z, Y);
            const RefQp q = r.build_qp(dU, Z);
            const RefQpSolution s = solve_reference_qp(q, 1e-10, 100);
            const auto a = drv.ask(qp_command(q));
            if (std::getenv("NMPCGEN_VERIFY_DUMP_QP")) std::ofstream(std::getenv("NMPCGEN_VERIFY_DUMP_QP")) << qp_command(q) << "\n";
            size_t pos = 2;
            // 0: solved; 5: an interior point's QP_STALLED (its precision's floor), compared as a solution
            if (s.status == REF_QP_SUCCESS && a.size() > 1 && (a[0] == 0 || a[0] == 5)) {
                for (int i = 0; i <= N; ++i) dev["QP solutions"].add(take(a, pos, ref.nz()), s.dz[i]);
                for (int i = 0; i < N; ++i) dev["QP solutions"].add(take(a, pos, NU), s.du[i]);
            } else if (s.status == REF_QP_SUCCESS) {
                if (opt.verbose)
                    std::printf("scenario %d: generated QP status %g after %g iterations, reference converged in %d\n", k,
                                a.empty() ? -1.0 : a[0], a.size() > 1 ? a[1] : -1.0, s.iterations);
                dev["QP solutions"].add(1.0, 0.0);  // generated QP failed where the reference did not
                dev["QP solutions"].add(INFINITY, 0.0);
            }
        }
        // SQP iterates after 1..K iterations from the same cold start
        for (int it = 1; it <= K; ++it) {
            ReferenceSolver r(spec);
            r.options.qp_max_iterations = std::max(200, r.options.qp_max_iterations);  // the reference may take its time
            r.options.max_sqp_iterations = it;
            set_ref(r, sc);
            const RefResult rr = r.solve();
            drv.ask("R");
            const auto a = drv.ask("S " + std::to_string(it) + " " + std::to_string(ls) + state_text(sc));
            size_t pos = 5;
            const MatrixXd u = plan_of(a, pos);
            if (rr.status == RefStatus::QpFailure && static_cast<int>(a[0]) != 4) {
                ++reference_failures;  // the judge could not solve its QP: nothing to compare against
                continue;
            }
            if ((static_cast<int>(a[0]) == 3) != (rr.status == RefStatus::MinStep)) ++minstep_mismatch;
            if (opt.verbose)
                std::printf("scenario %d iterations %d: status generated %d reference %d, |du| %.3e\n", k, it, static_cast<int>(a[0]),
                            static_cast<int>(rr.status), (scale_u(u) - scale_u(rr.u)).cwiseAbs().maxCoeff());
            dev["SQP iterates"].add(Eigen::Map<const VectorXd>(scale_u(u).data(), N * NU), Eigen::Map<const VectorXd>(scale_u(rr.u).data(), N * NU));
            if (it == K) dev["first control (SQP)"].add(scale_u(u).row(0).transpose(), scale_u(rr.u).row(0).transpose());
        }
        // one RTI step (prepare at z_0, feedback with the same z_0) from identical conditions
        {
            ReferenceSolver r(spec);
            r.options.qp_max_iterations = std::max(200, r.options.qp_max_iterations);
            r.options.mode = SolverOptions::Mode::Rti;
            set_ref(r, sc);
            r.prepare();
            set_ref(r, sc);
            const RefResult rr = r.feedback();
            drv.ask("R");
            drv.ask("Z" + state_text(sc));
            const auto a = drv.ask("T" + state_text(sc));
            size_t pos = 5;
            const MatrixXd u = plan_of(a, pos);
            if (rr.status == RefStatus::QpFailure && static_cast<int>(a[0]) != 4) ++reference_failures;
            else dev["first control (RTI)"].add(scale_u(u).row(0).transpose(), scale_u(rr.u).row(0).transpose());
        }
        // one RTI step after an SQP solve at z_0: prepare() has a plan (its advanced-step iterations run,
        // rti_preparation_iterations > 0) and predicts the next state; the feedback gets z_0 again
        {
            ReferenceSolver r(spec);
            r.options.qp_max_iterations = std::max(200, r.options.qp_max_iterations);
            set_ref(r, sc);
            const RefResult r0 = r.solve();
            r.options.mode = SolverOptions::Mode::Rti;
            r.prepare();
            set_ref(r, sc);
            const RefResult rr = r.feedback();
            drv.ask("R");
            const auto a0 = drv.ask("S " + std::to_string(K) + " " + std::to_string(ls) + state_text(sc));
            const auto a = drv.ask("T" + state_text(sc));
            size_t pos0 = 5, pos = 5;
            const MatrixXd u0 = plan_of(a0, pos0), u = plan_of(a, pos);
            // compared only from the same plan: where the SQPs' plans differ beyond the SQP tolerance (or
            // the judge's QP failed), the first check above has counted it
            const bool same_start = (scale_u(u0) - scale_u(r0.u)).cwiseAbs().maxCoeff() <= tol_sqp;
            if (same_start && !(rr.status == RefStatus::QpFailure && static_cast<int>(a[0]) != 4))
                dev["first control (RTI after a solve)"].add(scale_u(u).row(0).transpose(), scale_u(rr.u).row(0).transpose());
        }
        // distance of the fixed-iteration first control from the converged optimum (generated code)
        {
            drv.ask("R");
            const auto a = drv.ask("S " + std::to_string(K) + " " + std::to_string(ls) + state_text(sc));
            drv.ask("R");
            const auto b = drv.ask("S 200 " + std::to_string(ls) + state_text(sc));
            size_t pa = 5, pb = 5;
            dev["fixed-iteration vs converged u0"].add(scale_u(plan_of(a, pa)).row(0).transpose(), scale_u(plan_of(b, pb)).row(0).transpose());
        }
    }
    // closed loop on the model: generated controls applied, both solvers warm-started in lockstep
    for (int mode = 0; mode < 2; ++mode) {
        ReferenceSolver r(spec);
            r.options.qp_max_iterations = std::max(200, r.options.qp_max_iterations);  // the reference may take its time
        if (mode == 1) r.options.mode = SolverOptions::Mode::Rti;
        drv.ask("R");
        Scenario sc = random_scenario(0);
        VectorXd x = sc.x, yprev = sc.y_prev, u = sc.u_prev;
        const int cycles = mode == 0 ? opt.closed_loop_cycles : opt.closed_loop_cycles / 2;
        for (int c = 0; c < cycles; ++c) {
            sc.x = x; sc.y_prev = yprev; sc.u_prev = u;
            for (int i = 0; i <= N; ++i)
                for (int o = 0; o < NY; ++o) sc.ref(i, o) = spec.outputs[o].min + (spec.outputs[o].max - spec.outputs[o].min) * (((c / 25) % 3) + 1) / 4.0;
            MatrixXd ur;
            RefStatus rs = RefStatus::Success;
            if (mode == 0) {
                set_ref(r, sc);
                const RefResult rr = r.solve();
                ur = rr.u;
                rs = rr.status;
            } else {
                if (c == 0) {  // the first preparation needs a z_0 to linearise at
                    set_ref(r, sc);
                    drv.ask("Z" + state_text(sc));
                }
                r.prepare();
                set_ref(r, sc);
                const RefResult rr = r.feedback();
                ur = rr.u;
                rs = rr.status;
            }
            const auto a = drv.ask(std::string(mode == 0 ? "S " + std::to_string(K) + " " + std::to_string(ls) : "T") + state_text(sc));
            size_t pos = 5;
            const MatrixXd ug = plan_of(a, pos);
            if (rs == RefStatus::QpFailure && static_cast<int>(a[0]) != 4) {
                ++reference_failures;
                // the reference's fallback is not the generated plan: without this, the next cycles would
                // compare solves from different warm starts (SQP only; RTI keeps its own linearisation)
                if (mode == 0) r.adopt_plan(ug);
            } else
            dev[mode == 0 ? "first control (closed loop)" : "RTI closed loop"].add(scale_u(ug).row(0).transpose(), scale_u(ur).row(0).transpose());
            if (opt.verbose)
                std::printf("cycle %3d mode %d status %d |du0| %.3e\n", c, mode, static_cast<int>(a[0]),
                            (scale_u(ug).row(0) - scale_u(ur).row(0)).cwiseAbs().maxCoeff());
            // the model is the plant; the generated control is applied
            VectorXd xn, y;
            u = ug.row(0).transpose();
            model.step<double>(x, model.network_input(u, yprev), xn, y);
            x = xn;
            yprev = y;
        }
    }
    drv.ask("R");

    // table
    bool ok = true;
    std::string first_fail;
    std::printf("%-34s %12s %12s %12s %8s  %s\n", "quantity", "max |dev|", "max rel", "tolerance", "values", "result");
    for (const char* q : order) {
        const Deviation& d = dev[q];
        const bool pass = d.pass();
        if (!pass && ok) first_fail = q;
        ok = ok && pass;
        std::printf("%-34s %12.3e %12.3e %12s %8ld  %s\n", q, d.abs, d.rel,
                    d.informative ? "-" : Out::fmt(d.tol).c_str(), d.count, d.informative ? "info" : (pass ? "ok" : "FAIL"));
    }
    std::printf("(controls are compared in units of their hardware range; \"fixed-iteration vs converged\" is the "
                "generated solver with max_iterations = %d against 200 iterations)\n", K);
    if (reference_failures)
        std::printf("note: the reference solver's QP failed in %d solves where the generated one succeeded; those were not compared\n",
                    reference_failures);
    if (minstep_mismatch) std::printf("note: %d solves ended in MINSTEP in one solver only\n", minstep_mismatch);
    if (ok) std::printf("verify: PASS\n");
    else std::printf("verify: FAIL %s\n", first_fail.c_str());
    return ok ? 0 : 1;
}

}  // namespace nmpcgen
