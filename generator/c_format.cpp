#include "c_format.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace nmpcgen {

namespace {

// The shortest "%.<n>g" text that reads back as exactly x: in double 17 digits always suffice, in
// float 9 (x is already a float value then).
std::string shortest_round_trip(double x, bool as_float) {
    char buf[64];
    for (int digits = 1; digits <= 17; ++digits) {
        std::snprintf(buf, sizeof buf, "%.*g", digits, x);
        const bool same = as_float ? std::strtof(buf, nullptr) == static_cast<float>(x) : std::strtod(buf, nullptr) == x;
        if (same) break;
    }
    return buf;
}

}  // namespace

std::string c_literal(double x, Precision p) {
    const bool as_float = p == Precision::Float;
    std::string s = shortest_round_trip(as_float ? static_cast<double>(static_cast<float>(x)) : x, as_float);
    if (s.find_first_of(".eE") == std::string::npos) s += ".0";  // "1f" is not a C literal, "1.0f" is
    if (as_float) s += "f";
    return s;
}

std::string c_csv(const std::vector<double>& v, Precision p) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + c_literal(v[i], p);
    return s;
}

std::string c_list(const std::vector<double>& v, Precision p, int per_line) {
    std::string s = "    ";
    for (size_t i = 0; i < v.size(); ++i) {
        s += c_literal(v[i], p);
        if (i + 1 < v.size()) s += (static_cast<int>(i + 1) % per_line == 0) ? ",\n    " : ", ";
    }
    return s;
}

std::string c_rows(const Matrix& m, Precision p) {
    std::string s;
    for (int r = 0; r < m.rows; ++r) {
        std::vector<double> row(m.data.begin() + static_cast<long>(r) * m.cols, m.data.begin() + static_cast<long>(r + 1) * m.cols);
        std::string body = c_list(row, p);
        s += "    {\n    " + body + "\n    }";
        if (r + 1 < m.rows) s += ",\n";
    }
    return s;
}

}  // namespace nmpcgen
