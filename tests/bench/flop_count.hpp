// A double that counts the floating-point operations done on it. The benchmark compiles a copy of the
// generated C (prefix renamed, <name>_real = nmpc_bench::Counted) as C++ with it, runs the same calls as
// the timed code once, and so obtains their exact operation counts: every +, -, *, / is one operation
// (a multiply-add is two, as an FMA counts), square roots and transcendental calls are counted apart.
#pragma once

#include <cmath>

#include "bench_registry.hpp"  // OpCounts

namespace nmpc_bench {

inline OpCounts& op_counts() {
    static OpCounts c;
    return c;
}

struct Counted {
    double v;
    Counted() = default;
    Counted(double x) : v(x) {}  // NOLINT: implicit, as the C code mixes literals and reals freely
    explicit operator double() const { return v; }
    explicit operator float() const { return static_cast<float>(v); }
    explicit operator int() const { return static_cast<int>(v); }
    Counted& operator+=(Counted o) { ++op_counts().add; v += o.v; return *this; }
    Counted& operator-=(Counted o) { ++op_counts().add; v -= o.v; return *this; }
    Counted& operator*=(Counted o) { ++op_counts().mul; v *= o.v; return *this; }
    Counted& operator/=(Counted o) { ++op_counts().div; v /= o.v; return *this; }
    friend Counted operator+(Counted a, Counted b) { ++op_counts().add; return a.v + b.v; }
    friend Counted operator-(Counted a, Counted b) { ++op_counts().add; return a.v - b.v; }
    friend Counted operator*(Counted a, Counted b) { ++op_counts().mul; return a.v * b.v; }
    friend Counted operator/(Counted a, Counted b) { ++op_counts().div; return a.v / b.v; }
    friend Counted operator-(Counted a) { return -a.v; }  // a sign flip, not an operation
    friend Counted operator+(Counted a) { return a; }
    friend bool operator<(Counted a, Counted b) { ++op_counts().compare; return a.v < b.v; }
    friend bool operator>(Counted a, Counted b) { ++op_counts().compare; return a.v > b.v; }
    friend bool operator<=(Counted a, Counted b) { ++op_counts().compare; return a.v <= b.v; }
    friend bool operator>=(Counted a, Counted b) { ++op_counts().compare; return a.v >= b.v; }
    friend bool operator==(Counted a, Counted b) { ++op_counts().compare; return a.v == b.v; }
    friend bool operator!=(Counted a, Counted b) { ++op_counts().compare; return a.v != b.v; }
};

}  // namespace nmpc_bench

// the <math.h> functions the generated code calls on reals
inline nmpc_bench::Counted exp(nmpc_bench::Counted x) { ++nmpc_bench::op_counts().transcendental; return std::exp(x.v); }
inline nmpc_bench::Counted tanh(nmpc_bench::Counted x) { ++nmpc_bench::op_counts().transcendental; return std::tanh(x.v); }
inline nmpc_bench::Counted log1p(nmpc_bench::Counted x) { ++nmpc_bench::op_counts().transcendental; return std::log1p(x.v); }
inline nmpc_bench::Counted expf(nmpc_bench::Counted x) { return exp(x); }
inline nmpc_bench::Counted tanhf(nmpc_bench::Counted x) { return tanh(x); }
inline nmpc_bench::Counted log1pf(nmpc_bench::Counted x) { return log1p(x); }
inline nmpc_bench::Counted sqrt(nmpc_bench::Counted x) { ++nmpc_bench::op_counts().sqrt; return std::sqrt(x.v); }
// (a sign, not an operation)
inline nmpc_bench::Counted fabs(nmpc_bench::Counted x) { return std::fabs(x.v); }
