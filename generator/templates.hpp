// The C templates of templates/, compiled into the generator binary so it runs from anywhere.
#pragma once

#include <string>

namespace nmpcgen {

// Contents of templates/<file>; throws std::out_of_range for an unknown name.
const std::string& template_text(const std::string& file);

}  // namespace nmpcgen
