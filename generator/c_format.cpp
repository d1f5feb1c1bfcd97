#include "c_format.hpp"

#include <cmath>
#include <cstdio>

namespace nmpcgen {

std::string c_literal(double x, Precision p) {
    char buf[64];
    if (p == Precision::Float) std::snprintf(buf, sizeof buf, "%.9g", static_cast<double>(static_cast<float>(x)));
    else std::snprintf(buf, sizeof buf, "%.17g", x);
    std::string s = buf;
    if (s.find_first_of(".eE") == std::string::npos) s += ".0";  // "1f" is not a C literal, "1.0f" is
    if (p == Precision::Float) s += "f";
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
