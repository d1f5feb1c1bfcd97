// The algorithm sources instantiated without a spec (tests/solver/instance_*.in): one entry per
// instance, registered by its adapter.
#pragma once

#include <string>
#include <vector>

struct SolverInstance {
    std::string name;
    std::string method;  // "riccati", "condensed" or "active_set"
    bool is_float;
    // one solve from x0 (u_prev = 0) to y_ref at every stage; rti: prepare + feedback; returns the status
    int (*solve)(double x0, double y_ref, int rti, double u[4]);
    const char* (*status_string)(int status);
    int success, minstep;  // the instance's <NAME>_SUCCESS and _MINSTEP
};

inline std::vector<SolverInstance>& solver_instances() {
    static std::vector<SolverInstance> all;
    return all;
}
