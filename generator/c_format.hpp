// Number and table formatting for emitted C: every number prints as the shortest literal that reads back
// exactly (a float with an f suffix), so generated tables hold exactly the spec's values.
#pragma once

#include <string>
#include <vector>

#include "spec.hpp"

namespace nmpcgen {

std::string c_literal(double x, Precision p);
// "a, b, c" on one line
std::string c_csv(const std::vector<double>& v, Precision p);
// "a, b, c" on lines of at most `per_line` numbers, indented by 4 spaces
std::string c_list(const std::vector<double>& v, Precision p, int per_line = 4);
// "{ row0 },\n{ row1 }" for a row-major matrix
std::string c_rows(const Matrix& m, Precision p);

}  // namespace nmpcgen
