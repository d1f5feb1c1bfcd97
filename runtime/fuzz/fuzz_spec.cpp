// libFuzzer target: the spec parser and, when parsing succeeds, the validator.
#include <cstddef>
#include <cstdint>
#include <string>

#include "spec_parse.hpp"
#include "spec_validate.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    nmpcgen::Diagnostics diag;
    auto spec = nmpcgen::parse_spec(text, diag);
    if (spec) {
        nmpcgen::Diagnostics d2;
        (void)nmpcgen::validate_spec(*spec, d2);
    }
    return 0;
}
