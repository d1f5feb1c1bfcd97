#include "inprocess_loop.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>

namespace rtloop {

namespace {
// Rounding to binary32 and back, as the float32 payload does. Through a volatile: GCC 12.2's SLP vectorizer
// at -O3 drops the double->float->double round trip of these short loops (observed here; -fno-tree-slp-vectorize
// or -O2 keep it).
double f32r(double v, bool on) {
    if (!on) return v;
    volatile float f = static_cast<float>(v);
    return static_cast<double>(f);
}
double clampd(double v, double lo, double hi) { return v < lo ? lo : v > hi ? hi : v; }
}  // namespace

std::vector<Cycle> run(const LoopConfig& c, const Events* ev) {
    ecusim::Scenario sc(c.scenario);
    auto solver = std::make_unique<NMPC(solver)>();
    NMPC(model) obs;
    NMPC(model_init)(&obs);
    bool reset_needed = true;
    long session_start_k = 0;
    double u_cmd[NU], y[NY], ua[NU], yref[NREF * NY];
    sc.open_loop_input(u_cmd);
    std::vector<Cycle> out;
    out.reserve(static_cast<size_t>(c.cycles));
    for (long k = 0; k < c.cycles; ++k) {
        if (ev && std::find(ev->restarts.begin(), ev->restarts.end(), k) != ev->restarts.end()) {
            session_start_k = k;
            sc.open_loop_input(u_cmd);
        }
        Cycle cy;
        sc.step(u_cmd, y, ua);
        cy.enabled = k - session_start_k >= c.scenario.warmup;
        sc.horizon_reference(k, yref);
        for (int j = 0; j < NY; ++j) cy.y[j] = y[j] = f32r(y[j], c.f32);
        for (int j = 0; j < NU; ++j) cy.u_applied[j] = ua[j] = f32r(ua[j], c.f32);
        for (double& r : yref) r = f32r(r, c.f32);
        for (double& u : cy.u_reply) u = NAN;
        const size_t kk = static_cast<size_t>(k);
        const bool processed = ev && !ev->processed.empty() ? ev->processed.at(kk) != 0 : true;
        if (processed) {
            const bool start = ev && !ev->session_start.empty() ? ev->session_start.at(kk) != 0 : k == 0;
            if (start) {  // the runtime resets the controller at a session start
                NMPC(model_init)(&obs);
                reset_needed = true;
            }
            NMPC(model_observe)(&obs, ua, y, nullptr);
            if (!cy.enabled) {
                reset_needed = true;
                for (int j = 0; j < NU; ++j) cy.u_reply[j] = ua[j];
            } else {
                if (reset_needed) {
                    NMPC(solver_init)(solver.get());
                    if (c.mode == 0) solver->opt.rti = 0;
                    if (c.mode == 1) solver->opt.rti = 1;
                    if (c.max_iterations > 0) solver->opt.max_sqp_iterations = c.max_iterations;
                    reset_needed = false;
                }
                NMPC(solver_set_initial_state)(solver.get(), obs.x, obs.y_prev, ua);
                for (int i = 0; i < NREF; ++i) NMPC(solver_set_reference)(solver.get(), i, yref + i * NY);
                if (solver->opt.rti)
                    NMPC(solver_feedback)(solver.get());
                else
                    NMPC(solver_solve)(solver.get());
                NMPC(real) plan[NMPC_UP(N)][NU];
                NMPC(solver_get_plan)(solver.get(), plan, nullptr, nullptr);
                for (int j = 0; j < NU; ++j)
                    cy.u_reply[j] = f32r(clampd(plan[0][j], sc.u_lower(j), sc.u_upper(j)), c.f32);
                if (solver->opt.rti) NMPC(solver_prepare)(solver.get());
            }
        }
        const bool used = ev && !ev->reply.empty() ? ev->reply.at(kk) != 0 : processed;
        if (!cy.enabled)
            sc.open_loop_input(u_cmd);
        else if (used)
            std::copy(cy.u_reply, cy.u_reply + NU, u_cmd);
        std::copy(u_cmd, u_cmd + NU, cy.u_cmd);
        out.push_back(cy);
    }
    return out;
}

int SimLog::col(const std::string& name) const {
    const auto it = std::find(columns.begin(), columns.end(), name);
    if (it == columns.end()) throw std::runtime_error("no column " + name);
    return static_cast<int>(it - columns.begin());
}

double SimLog::num(size_t row, const std::string& name) const {
    return std::strtod(rows.at(row).at(static_cast<size_t>(col(name))).c_str(), nullptr);
}

SimLog read_sim_log(const std::string& path) {
    std::ifstream f(path);
    if (!f) throw std::runtime_error("cannot open " + path);
    SimLog l;
    std::string line;
    auto split = [](const std::string& s) {
        std::vector<std::string> v;
        std::stringstream ss(s);
        std::string item;
        while (std::getline(ss, item, ',')) v.push_back(item);
        return v;
    };
    if (std::getline(f, line)) l.columns = split(line);
    while (std::getline(f, line))
        if (!line.empty()) l.rows.push_back(split(line));
    return l;
}

}  // namespace rtloop
