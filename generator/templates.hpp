// The C templates of templates/ and the algorithm and binding sources of solver/ and bindings/, compiled into the generator
// binary so it runs from anywhere.
#pragma once

#include <map>
#include <string>

namespace nmpcgen {

// Contents of templates/<file>; throws std::out_of_range for an unknown name.
const std::string& template_text(const std::string& file);

// Every file of solver/ by its name: copied verbatim into each generated folder with a solver.
const std::map<std::string, std::string>& algorithm_sources();

// Every file of bindings/ by its name: copied verbatim into a folder generated with --python or --mex.
const std::map<std::string, std::string>& binding_sources();

}  // namespace nmpcgen
