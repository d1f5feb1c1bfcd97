// rt_control_dump - control sequences for the cross-architecture check (runtime/run_aarch64_tests.sh).
//   rt_control_dump closed --cycles N [--mode sqp|rti] OUT    closed loop (plant + observer + solver)
//   rt_control_dump replay IN OUT [--mode sqp|rti]            observer + solver fed with IN's y and u_applied
//   rt_control_dump compare A B RTOL ATOL                      |a-b| <= ATOL + RTOL*|b| for every value
// Lines: k enabled y[NY] u_applied[NU] u_reply[NU] u_cmd[NU], printed with %.17g (exact round trip).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "inprocess_loop.hpp"

using namespace rtloop;

namespace {

int usage() {
    std::fprintf(stderr, "usage: rt_control_dump closed --cycles N [--mode sqp|rti] OUT | replay IN OUT [--mode sqp|rti]"
                         " | compare A B RTOL ATOL\n");
    return 2;
}

void write_line(FILE* f, long k, const Cycle& c) {
    std::fprintf(f, "%ld %d", k, c.enabled ? 1 : 0);
    for (double v : c.y) std::fprintf(f, " %.17g", v);
    for (double v : c.u_applied) std::fprintf(f, " %.17g", v);
    for (double v : c.u_reply) std::fprintf(f, " %.17g", v);
    for (double v : c.u_cmd) std::fprintf(f, " %.17g", v);
    std::fprintf(f, "\n");
}

std::vector<std::vector<double>> read_rows(const std::string& path) {
    std::ifstream f(path);
    if (!f) {
        std::fprintf(stderr, "rt_control_dump: cannot open %s\n", path.c_str());
        std::exit(2);
    }
    std::vector<std::vector<double>> rows;
    std::string line;
    while (std::getline(f, line)) {
        std::istringstream s(line);
        std::vector<double> r;
        std::string tok;
        while (s >> tok) r.push_back(std::strtod(tok.c_str(), nullptr));
        if (!r.empty()) rows.push_back(r);
    }
    return rows;
}

int mode_of(int argc, char** argv) {
    for (int i = 1; i + 1 < argc; ++i)
        if (!std::strcmp(argv[i], "--mode")) {
            if (!std::strcmp(argv[i + 1], "rti")) return 1;
            if (!std::strcmp(argv[i + 1], "sqp")) return 0;
            std::fprintf(stderr, "rt_control_dump: --mode: expected sqp or rti, got '%s'\n", argv[i + 1]);
            std::exit(2);
        }
    return -1;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) return usage();
    const std::string cmd = argv[1];
    if (cmd == "closed") {
        LoopConfig c;
        c.mode = mode_of(argc, argv);
        const char* out = nullptr;
        for (int i = 2; i < argc; ++i) {
            if (!std::strcmp(argv[i], "--cycles") && i + 1 < argc) c.cycles = std::atol(argv[++i]);
            else if (!std::strcmp(argv[i], "--mode")) ++i;
            else out = argv[i];
        }
        if (!out || c.cycles <= 0) return usage();
        const auto cycles = run(c);
        FILE* f = std::fopen(out, "w");
        if (!f) return 2;
        for (size_t k = 0; k < cycles.size(); ++k) write_line(f, static_cast<long>(k), cycles[k]);
        std::fclose(f);
        return 0;
    }
    if (cmd == "replay") {
        if (argc < 4) return usage();
        const int mode = mode_of(argc, argv);
        const auto rows = read_rows(argv[2]);
        ecusim::Scenario sc(ecusim::ScenarioConfig{});
        auto s = std::make_unique<NMPC(solver)>();
        NMPC(model) obs;
        NMPC(model_init)(&obs);
        bool reset = true;
        FILE* f = std::fopen(argv[3], "w");
        if (!f) return 2;
        for (const auto& r : rows) {
            Cycle c;
            const long k = static_cast<long>(r.at(0));
            c.enabled = r.at(1) != 0;
            for (int j = 0; j < NY; ++j) c.y[j] = r.at(2 + j);
            for (int j = 0; j < NU; ++j) c.u_applied[j] = r.at(2 + NY + j);
            for (int j = 0; j < NU; ++j) c.u_reply[j] = NAN, c.u_cmd[j] = r.at(2 + NY + 2 * NU + j);
            NMPC(model_observe)(&obs, c.u_applied, c.y, nullptr);
            if (!c.enabled) {
                reset = true;
                for (int j = 0; j < NU; ++j) c.u_reply[j] = c.u_applied[j];
            } else {
                if (reset) {
                    NMPC(solver_init)(s.get());
                    if (mode >= 0) s->opt.rti = mode;
                    reset = false;
                }
                double yref[NREF * NY];
                sc.horizon_reference(k, yref);
                NMPC(solver_set_initial_state)(s.get(), obs.x, obs.y_prev, c.u_applied);
                for (int i = 0; i < NREF; ++i) NMPC(solver_set_reference)(s.get(), i, yref + i * NY);
                if (s->opt.rti) NMPC(solver_feedback)(s.get()); else NMPC(solver_solve)(s.get());
                NMPC(real) plan[NMPC_UP(N)][NU];
                NMPC(solver_get_plan)(s.get(), plan, nullptr, nullptr);
                for (int j = 0; j < NU; ++j) c.u_reply[j] = plan[0][j];
                if (s->opt.rti) NMPC(solver_prepare)(s.get());
            }
            write_line(f, k, c);
        }
        std::fclose(f);
        return 0;
    }
    if (cmd == "compare") {
        if (argc < 6) return usage();
        const auto a = read_rows(argv[2]), b = read_rows(argv[3]);
        const double rtol = std::atof(argv[4]), atol = std::atof(argv[5]);
        if (a.size() != b.size() || a.empty()) {
            std::printf("compare: %zu vs %zu lines\n", a.size(), b.size());
            return 1;
        }
        double max_abs = 0, max_rel = 0;
        long bad = 0, exact = 0, n = 0;
        const size_t first_u = 2 + NY + NU;  // u_reply and u_cmd columns
        for (size_t i = 0; i < a.size(); ++i) {
            if (a[i].size() != b[i].size()) return 1;
            for (size_t j = first_u; j < a[i].size(); ++j) {
                const double x = a[i][j], y = b[i][j];
                if (std::isnan(x) && std::isnan(y)) continue;
                const double d = std::fabs(x - y);
                ++n;
                if (d == 0) ++exact;
                if (!(d <= atol + rtol * std::fabs(y))) ++bad;
                if (d > max_abs) max_abs = d;
                if (y != 0 && d / std::fabs(y) > max_rel) max_rel = d / std::fabs(y);
            }
        }
        std::printf("compare: %zu cycles, %ld control values, %ld bit-identical, max |diff| %.3g, max rel %.3g, "
                    "%ld beyond atol %.1g + rtol %.1g\n", a.size(), n, exact, max_abs, max_rel, bad, atol, rtol);
        return bad ? 1 : 0;
    }
    return usage();
}
