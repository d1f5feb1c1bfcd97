# libFuzzer targets of the runtime (built with clang; from runtime/CMakeLists.txt as an external project,
# or directly: cmake -S runtime/fuzz -B build-fuzz -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++).
#   fuzz_packet: the protocol parser (nmpc_unpack_request/reply, nmpc_peek_header) and a pack round trip
#   fuzz_spec:   the generator's spec parser and validator (generator/spec_parse.cpp, spec_validate.cpp)
cmake_minimum_required(VERSION 3.20)
project(nmpcgen_runtime_fuzz C CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_C_STANDARD 99)
if(NOT NMPCGEN_ROOT)
  get_filename_component(NMPCGEN_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
endif()
find_package(nlohmann_json 3 REQUIRED)
set(FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g)

add_executable(fuzz_packet fuzz_packet.c ${NMPCGEN_ROOT}/runtime/proto/nmpc_proto.c)
target_include_directories(fuzz_packet PRIVATE ${NMPCGEN_ROOT}/runtime/proto)
target_compile_options(fuzz_packet PRIVATE ${FUZZ_FLAGS} -Wall -Wextra)
target_link_options(fuzz_packet PRIVATE ${FUZZ_FLAGS})
target_link_libraries(fuzz_packet PRIVATE m)

add_executable(fuzz_spec fuzz_spec.cpp ${NMPCGEN_ROOT}/generator/spec_parse.cpp ${NMPCGEN_ROOT}/generator/spec_validate.cpp)
target_include_directories(fuzz_spec PRIVATE ${NMPCGEN_ROOT}/generator)
target_compile_options(fuzz_spec PRIVATE ${FUZZ_FLAGS})
target_link_options(fuzz_spec PRIVATE ${FUZZ_FLAGS})
target_link_libraries(fuzz_spec PRIVATE nlohmann_json::nlohmann_json)
