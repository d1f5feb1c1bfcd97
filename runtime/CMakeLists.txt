# The UDP runtime for the board next to the ECU, the ECU-side protocol library, the ECU simulator and
# their tests (docs/runtime.md, docs/protocol.md).
#
# Two ways in:
#  - from the top level (add_subdirectory(runtime)): the solver is generated at build time with
#    nmpcgen_add_solver() and the generator of this build;
#  - standalone (cmake -S runtime ...), for cross builds and for a Pi without the generator's
#    dependencies: the solver comes from NMPCGEN_GENERATED_DIR (a folder written by `nmpcgen generate`)
#    or is generated at build time by NMPCGEN_EXECUTABLE (a host nmpcgen binary).
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.20)
  project(nmpcgen_runtime VERSION 0.1.0 LANGUAGES C CXX)
  set(CMAKE_CXX_STANDARD 17)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  set(CMAKE_CXX_EXTENSIONS OFF)
  set(CMAKE_C_STANDARD 99)
  set(CMAKE_C_STANDARD_REQUIRED ON)
  set(CMAKE_C_EXTENSIONS OFF)
  if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
    set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
  endif()
  option(NMPCGEN_BUILD_TESTS "Build the runtime tests" ON)
  set(NMPCGEN_GENERATED_DIR "" CACHE PATH "Folder with the generated <name>_model/_qp/_solver.c/.h")
  set(NMPCGEN_EXECUTABLE "" CACHE FILEPATH "Host nmpcgen binary that generates the solver at build time")
  set(RT_STANDALONE ON)
  get_filename_component(NMPCGEN_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)
  if(NMPCGEN_BUILD_TESTS)
    enable_testing()
    find_package(GTest REQUIRED)
    include(GoogleTest)
  endif()
else()
  set(RT_STANDALONE OFF)
  set(NMPCGEN_ROOT ${PROJECT_SOURCE_DIR})
endif()

set(NMPCGEN_RUNTIME_SPEC ${NMPCGEN_ROOT}/specs/hcci.json CACHE FILEPATH "Spec the runtime is built for")
set(NMPCGEN_RUNTIME_NAME hcci CACHE STRING "The spec's name (prefix of the generated code)")
set(NMPCGEN_SANITIZE "" CACHE STRING "Sanitizers for the runtime, its solver and tests, e.g. address,undefined")
set(NMPCGEN_FP_CONTRACT_OFF OFF CACHE BOOL "-ffp-contract=off for the runtime's C and C++ (cross-arch comparison)")

find_package(Threads REQUIRED)

set(RT_C_WARNINGS -Wall -Wextra -Wpedantic -Werror)
set(RT_CXX_WARNINGS -Wall -Wextra)

function(rt_flags target)
  if(NMPCGEN_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=${NMPCGEN_SANITIZE} -fno-omit-frame-pointer
                                             -fno-sanitize-recover=all)
    target_link_options(${target} PRIVATE -fsanitize=${NMPCGEN_SANITIZE})
  endif()
  if(NMPCGEN_FP_CONTRACT_OFF)
    target_compile_options(${target} PRIVATE -ffp-contract=off)
  endif()
endfunction()

# ---- the generated solver ----
function(rt_add_solver target spec name)
  string(TOUPPER ${name} upper)
  if(NOT RT_STANDALONE)
    nmpcgen_add_solver(${target} SPEC ${spec} NAME ${name})
  else()
    if(NMPCGEN_GENERATED_DIR)
      set(dir ${NMPCGEN_GENERATED_DIR})
    elseif(NMPCGEN_EXECUTABLE)
      set(dir ${CMAKE_CURRENT_BINARY_DIR}/nmpcgen_${target})
      add_custom_command(
        OUTPUT ${dir}/${name}_model.c ${dir}/${name}_qp.c ${dir}/${name}_solver.c ${dir}/${name}_model.h
               ${dir}/${name}_qp.h ${dir}/${name}_solver.h
        COMMAND ${NMPCGEN_EXECUTABLE} generate ${spec} -o ${dir} -q
        DEPENDS ${spec} COMMENT "nmpcgen generate ${spec} (host generator)" VERBATIM)
    else()
      message(FATAL_ERROR "standalone runtime build: set NMPCGEN_GENERATED_DIR (output of `nmpcgen generate`) "
                          "or NMPCGEN_EXECUTABLE (a host nmpcgen binary)")
    endif()
    add_library(${target} STATIC ${dir}/${name}_model.c ${dir}/${name}_qp.c ${dir}/${name}_solver.c)
    target_include_directories(${target} PUBLIC ${dir})
    set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
    target_compile_definitions(${target} PRIVATE ${upper}_POSIX_CLOCK)
    target_link_libraries(${target} PUBLIC m)
  endif()
  rt_flags(${target})
endfunction()

# ---- ECU-side protocol library: plain C99, no POSIX ----
add_library(nmpc_proto STATIC proto/nmpc_proto.c)
target_include_directories(nmpc_proto PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/proto)
target_compile_options(nmpc_proto PRIVATE ${RT_C_WARNINGS})
target_link_libraries(nmpc_proto PUBLIC m)
rt_flags(nmpc_proto)

# ---- model-independent parts of the runtime ----
# The optional shared key's MAC is GNU Nettle's HMAC-SHA-256 (Debian: nettle-dev); without it the build
# has no --key (the cross build, unless an arm64 Nettle is installed).
find_path(RT_NETTLE_INCLUDE nettle/hmac.h)
find_library(RT_NETTLE_LIB nettle)
add_library(nmpc_rt_common STATIC src/rt_options.c src/rt_log.c src/rt_realtime.c src/rt_key.c)
target_include_directories(nmpc_rt_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_options(nmpc_rt_common PRIVATE ${RT_C_WARNINGS})
target_link_libraries(nmpc_rt_common PUBLIC nmpc_proto m)
if(RT_NETTLE_INCLUDE AND RT_NETTLE_LIB)
  target_compile_definitions(nmpc_rt_common PRIVATE RT_HAVE_NETTLE)
  target_include_directories(nmpc_rt_common PRIVATE ${RT_NETTLE_INCLUDE})
  target_link_libraries(nmpc_rt_common PUBLIC ${RT_NETTLE_LIB})
else()
  message(STATUS "runtime: GNU Nettle not found (nettle-dev): built without the shared key (--key)")
endif()
rt_flags(nmpc_rt_common)

# nmpc_runtime_for_spec(<name> <solver target> <spec>): the runtime built against one generated solver:
#   nmpc_rt_<name> (library: rt_server + binding) and the executable nmpc_runtime_<name>. The binding also
#   carries the spec's output ranges (the runtime's plausibility limits), read from the spec here.
function(nmpc_runtime_for_spec name solver spec)
  set(RT_NAME ${name})
  string(TOUPPER ${name} RT_NAME_UPPER)
  file(READ ${spec} spec_text)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${spec})
  string(JSON n_out ERROR_VARIABLE json_err LENGTH "${spec_text}" outputs)
  if(json_err)
    message(FATAL_ERROR "runtime: ${spec}: outputs: ${json_err}")
  endif()
  set(ranges "")
  math(EXPR last "${n_out} - 1")
  foreach(i RANGE ${last})
    string(JSON lo ERROR_VARIABLE e1 GET "${spec_text}" outputs ${i} range 0)
    string(JSON hi ERROR_VARIABLE e2 GET "${spec_text}" outputs ${i} range 1)
    if(e1 OR e2)  # no range: lo >= hi tells the runtime so
      set(lo 0)
      set(hi 0)
    endif()
    list(APPEND ranges "{${lo}, ${hi}}")
  endforeach()
  list(JOIN ranges ", " RT_Y_RANGE)
  set(RT_Y_RANGE_COUNT ${n_out})
  set(bdir ${CMAKE_CURRENT_BINARY_DIR}/binding_${name})
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/nmpc_binding.h.in ${bdir}/nmpc_binding.h @ONLY)
  add_library(nmpc_rt_${name} STATIC src/rt_server.c)
  target_include_directories(nmpc_rt_${name} PUBLIC ${bdir} ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(nmpc_rt_${name} PUBLIC nmpc_proto nmpc_rt_common ${solver} Threads::Threads m)
  target_compile_options(nmpc_rt_${name} PRIVATE ${RT_C_WARNINGS})
  rt_flags(nmpc_rt_${name})
  add_executable(nmpc_runtime_${name} src/rt_main.c)
  target_link_libraries(nmpc_runtime_${name} PRIVATE nmpc_rt_${name})
  target_compile_options(nmpc_runtime_${name} PRIVATE ${RT_C_WARNINGS})
  rt_flags(nmpc_runtime_${name})
endfunction()

set(RT_SPEC_NAME ${NMPCGEN_RUNTIME_NAME})
rt_add_solver(runtime_${RT_SPEC_NAME}_solver ${NMPCGEN_RUNTIME_SPEC} ${RT_SPEC_NAME})
nmpc_runtime_for_spec(${RT_SPEC_NAME} runtime_${RT_SPEC_NAME}_solver ${NMPCGEN_RUNTIME_SPEC})

# ---- ECU simulator (HCCI plant) ----
if(RT_SPEC_NAME STREQUAL "hcci")
  set(PLANT_DIR ${NMPCGEN_ROOT}/examples/hcci/plant)
  add_library(rt_hcci_plant STATIC ${PLANT_DIR}/hcci_plant.cpp)
  target_include_directories(rt_hcci_plant PUBLIC ${PLANT_DIR})
  target_compile_options(rt_hcci_plant PRIVATE ${RT_CXX_WARNINGS} $<$<CONFIG:>:-O2>)
  rt_flags(rt_hcci_plant)

  add_library(rt_hcci_scenario STATIC ecu_sim/hcci_scenario.cpp)
  target_include_directories(rt_hcci_scenario PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/ecu_sim)
  target_link_libraries(rt_hcci_scenario PUBLIC rt_hcci_plant nmpc_rt_hcci)
  target_compile_options(rt_hcci_scenario PRIVATE ${RT_CXX_WARNINGS})
  rt_flags(rt_hcci_scenario)

  add_executable(nmpc_ecu_sim ecu_sim/ecu_sim.cpp)
  target_link_libraries(nmpc_ecu_sim PRIVATE rt_hcci_scenario nmpc_proto)
  target_compile_options(nmpc_ecu_sim PRIVATE ${RT_CXX_WARNINGS})
  rt_flags(nmpc_ecu_sim)

  # in-process closed loop (reference of the loopback tests) and the control dump of the aarch64 check
  add_library(rt_inprocess STATIC tests/inprocess_loop.cpp)
  target_include_directories(rt_inprocess PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_link_libraries(rt_inprocess PUBLIC rt_hcci_scenario)
  target_compile_options(rt_inprocess PRIVATE ${RT_CXX_WARNINGS})
  rt_flags(rt_inprocess)
  add_executable(rt_control_dump tests/control_dump.cpp)
  target_link_libraries(rt_control_dump PRIVATE rt_inprocess)
  target_compile_options(rt_control_dump PRIVATE ${RT_CXX_WARNINGS})
  rt_flags(rt_control_dump)
endif()

# ---- tests ----
if(NMPCGEN_BUILD_TESTS)
  add_executable(runtime_unit_tests tests/test_proto.cpp tests/test_options.cpp tests/test_server.cpp
                                    tests/test_log.cpp)
  target_link_libraries(runtime_unit_tests PRIVATE nmpc_rt_${RT_SPEC_NAME} GTest::gtest_main)
  target_compile_definitions(runtime_unit_tests PRIVATE
    RT_FUZZ_REGRESSIONS="${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/packet"
    RT_DOCS_DIR="${NMPCGEN_ROOT}/docs"
    RT_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/test_tmp")
  target_compile_options(runtime_unit_tests PRIVATE ${RT_CXX_WARNINGS})
  rt_flags(runtime_unit_tests)
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/test_tmp)
  if(CMAKE_CROSSCOMPILING)
    gtest_discover_tests(runtime_unit_tests DISCOVERY_TIMEOUT 120 DISCOVERY_MODE PRE_TEST PROPERTIES LABELS runtime)
  else()
    gtest_discover_tests(runtime_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS runtime)
  endif()

  if(TARGET nmpc_ecu_sim)
    if(NMPCGEN_SANITIZE)
      set(RT_SANITIZED 1)
    else()
      set(RT_SANITIZED 0)
    endif()
    add_executable(runtime_loopback_tests tests/test_loopback.cpp)
    target_link_libraries(runtime_loopback_tests PRIVATE rt_inprocess GTest::gtest_main)
    target_compile_definitions(runtime_loopback_tests PRIVATE
      RT_RUNTIME_BIN="$<TARGET_FILE:nmpc_runtime_${RT_SPEC_NAME}>"
      RT_ECU_SIM_BIN="$<TARGET_FILE:nmpc_ecu_sim>"
      RT_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/loopback_tmp"
      RT_SANITIZED=${RT_SANITIZED})
    target_compile_options(runtime_loopback_tests PRIVATE ${RT_CXX_WARNINGS})
    rt_flags(runtime_loopback_tests)
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/loopback_tmp)
    if(NOT CMAKE_CROSSCOMPILING)
      gtest_discover_tests(runtime_loopback_tests DISCOVERY_TIMEOUT 60
                           PROPERTIES LABELS "runtime;loopback" TIMEOUT 300)
    endif()
  endif()

  # ---- fuzzing (libFuzzer needs clang; built as a separate clang project when this one is not) ----
  option(NMPCGEN_RUNTIME_FUZZ "Build and run the libFuzzer targets (needs clang)" ON)
  set(NMPCGEN_FUZZ_SECONDS 30 CACHE STRING "Bounded fuzzing time per target in the test suite")
  if(NMPCGEN_RUNTIME_FUZZ AND NOT CMAKE_CROSSCOMPILING)
    find_program(RT_CLANG NAMES clang clang-14)
    find_program(RT_CLANGXX NAMES clang++ clang++-14)
    set(RT_FUZZ_OK OFF)
    if(RT_CLANG AND RT_CLANGXX)
      set(probe ${CMAKE_CURRENT_BINARY_DIR}/fuzz_probe.c)
      file(WRITE ${probe} "#include <stddef.h>\n#include <stdint.h>\nint LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { (void)d; (void)n; return 0; }\n")
      execute_process(COMMAND ${RT_CLANG} -fsanitize=fuzzer ${probe} -o ${CMAKE_CURRENT_BINARY_DIR}/fuzz_probe
                      RESULT_VARIABLE probe_rc OUTPUT_QUIET ERROR_QUIET)
      if(probe_rc EQUAL 0)
        set(RT_FUZZ_OK ON)
      endif()
    endif()
    if(RT_FUZZ_OK)
      include(ExternalProject)
      set(FUZZ_BIN ${CMAKE_CURRENT_BINARY_DIR}/fuzz-build)
      # fuzz_server compiles rt_server.c with the generated solver of this build and its binding
      get_target_property(rt_solver_dir runtime_${RT_SPEC_NAME}_solver INTERFACE_INCLUDE_DIRECTORIES)
      string(TOUPPER ${RT_SPEC_NAME} rt_name_upper)
      ExternalProject_Add(runtime_fuzzers
        SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/fuzz
        BINARY_DIR ${FUZZ_BIN}
        CMAKE_ARGS -DCMAKE_C_COMPILER=${RT_CLANG} -DCMAKE_CXX_COMPILER=${RT_CLANGXX} -DCMAKE_BUILD_TYPE=RelWithDebInfo
                   -DNMPCGEN_ROOT=${NMPCGEN_ROOT} -DRT_SOLVER_DIR=${rt_solver_dir}
                   -DRT_BINDING_DIR=${CMAKE_CURRENT_BINARY_DIR}/binding_${RT_SPEC_NAME} -DRT_NAME_UPPER=${rt_name_upper}
        DEPENDS runtime_${RT_SPEC_NAME}_solver
        INSTALL_COMMAND ""
        BUILD_ALWAYS ON
        BUILD_BYPRODUCTS ${FUZZ_BIN}/fuzz_packet ${FUZZ_BIN}/fuzz_spec ${FUZZ_BIN}/fuzz_server)
      foreach(t packet spec server)
        set(work ${CMAKE_CURRENT_BINARY_DIR}/fuzz_work/${t})
        add_test(NAME fuzz_${t}_run
          COMMAND ${CMAKE_COMMAND} -DFUZZER=${FUZZ_BIN}/fuzz_${t} -DWORK=${work}
                  -DSEEDS=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${t}
                  -DREGRESSIONS=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/${t}
                  -DSECONDS=${NMPCGEN_FUZZ_SECONDS} -DMODE=fuzz
                  -P ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzzer.cmake)
        set_tests_properties(fuzz_${t}_run PROPERTIES LABELS "fuzz;runtime" TIMEOUT 300)
        add_test(NAME fuzz_${t}_regressions
          COMMAND ${CMAKE_COMMAND} -DFUZZER=${FUZZ_BIN}/fuzz_${t} -DWORK=${work}
                  -DSEEDS=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${t}
                  -DREGRESSIONS=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/${t} -DMODE=regressions
                  -P ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzzer.cmake)
        set_tests_properties(fuzz_${t}_regressions PROPERTIES LABELS "fuzz;runtime" TIMEOUT 120)
      endforeach()
    else()
      message(STATUS "runtime: clang with libFuzzer not found (clang, libclang-rt-14-dev): fuzz tests skipped")
    endif()
  endif()
endif()
