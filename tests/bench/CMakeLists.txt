# nmpc_bench (docs/performance.md): the generated HCCI solver and variants of it (other horizons, QP
# methods, float) timed on a recorded closed loop. Not a test of speed: the CTest entry below only runs
# it briefly so that it keeps building and working.
find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(STATUS "nmpc_bench: Google Benchmark (libbenchmark-dev) not found, benchmark not built")
  return()
endif()
include(CheckCCompilerFlag)
check_c_compiler_flag(-fcallgraph-info=su NMPCGEN_HAS_CALLGRAPH_INFO)

# extra flags for the generated C of the benchmark only, e.g. -march=native (printed by the benchmark)
set(NMPCGEN_BENCH_C_FLAGS "" CACHE STRING "extra compile flags for the generated C in nmpc_bench")
separate_arguments(bench_c_flags UNIX_COMMAND "${NMPCGEN_BENCH_C_FLAGS}")
string(TOUPPER "${CMAKE_BUILD_TYPE}" bench_cfg)
set(bench_c_flags_text "${CMAKE_C_FLAGS} ${CMAKE_C_FLAGS_${bench_cfg}} ${NMPCGEN_BENCH_C_FLAGS}")
string(STRIP "${bench_c_flags_text}" bench_c_flags_text)
set(bench_cxx_flags_text "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${bench_cfg}}")
string(STRIP "${bench_cxx_flags_text}" bench_cxx_flags_text)

set(HCCI_SPEC ${PROJECT_SOURCE_DIR}/specs/hcci.json)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/specs)
add_executable(bench_spec_variant spec_variant.cpp)
target_link_libraries(bench_spec_variant PRIVATE nlohmann_json::nlohmann_json)

set(BENCH_ADAPTERS "")
set(BENCH_LIBS "")
# bench_variant(<name> <spec> [HORIZON n] [METHOD m] [PRECISION p] [QP_MAX_ITERATIONS k] [LINE_SEARCH_STEPS k]
# [WIDE D:H] [NO_JACOBIAN_CACHE] [RTI_PREPARATION_ITERATIONS k]): a generated solver in nmpc_bench
function(bench_variant name)
  cmake_parse_arguments(A "NO_JACOBIAN_CACHE" "SPEC;HORIZON;METHOD;PRECISION;QP_MAX_ITERATIONS;LINE_SEARCH_STEPS;WIDE;RTI_PREPARATION_ITERATIONS" "" ${ARGN})
  if(A_SPEC)
    set(spec ${A_SPEC})
  else()
    set(spec ${CMAKE_CURRENT_BINARY_DIR}/specs/${name}.json)
    set(args --in ${HCCI_SPEC} --out ${spec} --name ${name})
    if(A_HORIZON)
      list(APPEND args --horizon ${A_HORIZON})
    endif()
    if(A_METHOD)
      list(APPEND args --qp-method ${A_METHOD})
    endif()
    if(A_PRECISION)
      list(APPEND args --precision ${A_PRECISION})
    endif()
    if(A_QP_MAX_ITERATIONS)
      list(APPEND args --qp-max-iterations ${A_QP_MAX_ITERATIONS})
    endif()
    if(A_NO_JACOBIAN_CACHE)
      list(APPEND args --jacobian-cache false)
    endif()
    if(A_LINE_SEARCH_STEPS)
      list(APPEND args --max-line-search-steps ${A_LINE_SEARCH_STEPS})
    endif()
    if(A_WIDE)
      list(APPEND args --wide ${A_WIDE})
    endif()
    if(DEFINED A_RTI_PREPARATION_ITERATIONS)
      list(APPEND args --rti-preparation-iterations ${A_RTI_PREPARATION_ITERATIONS})
    endif()
    add_custom_command(OUTPUT ${spec} COMMAND bench_spec_variant ${args} DEPENDS bench_spec_variant ${HCCI_SPEC} VERBATIM)
  endif()
  nmpcgen_add_solver(bench_${name} SPEC ${spec} NAME ${name})
  target_compile_options(bench_${name} PRIVATE -fstack-usage ${bench_c_flags})
  if(NMPCGEN_HAS_CALLGRAPH_INFO)
    target_compile_options(bench_${name} PRIVATE -fcallgraph-info=su)
  endif()
  string(TOUPPER ${name} NAME_UPPER)
  set(NAME ${name})
  set(SPEC_PATH ${spec})
  if(A_WIDE)
    set(OWN_LOOP true)
  else()
    set(OWN_LOOP false)
  endif()
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/bench_adapter.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}.cpp @ONLY)
  file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_objects.h
       CONTENT "#define ${NAME_UPPER}_BENCH_OBJECTS \"$<JOIN:$<TARGET_OBJECTS:bench_${name}>,;>\"\n")
  set(BENCH_ADAPTERS ${BENCH_ADAPTERS} ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}.cpp PARENT_SCOPE)
  set(BENCH_LIBS ${BENCH_LIBS} bench_${name} PARENT_SCOPE)
endfunction()

# N = 3: the spec as it is (auto), each QP method forced, float
bench_variant(hcci SPEC ${HCCI_SPEC})
bench_variant(hcci_r3 HORIZON 3 METHOD riccati)
bench_variant(hcci_c3 HORIZON 3 METHOD condensed)
bench_variant(hcci_nc NO_JACOBIAN_CACHE)  # the spec as it is but opt.jacobian_cache = 0: the cache's effect in one run
bench_variant(hcci_rti0 RTI_PREPARATION_ITERATIONS 0)  # the spec as it is but classic RTI (prepare() linearises at the shifted plan)
bench_variant(hcci_ls8 LINE_SEARCH_STEPS 8)  # the spec as it is but 8 line-search trials (the default) instead of its 4
bench_variant(hcci_fnc HORIZON 3 PRECISION float NO_JACOBIAN_CACHE)
bench_variant(hcci_f HORIZON 3 PRECISION float)
bench_variant(hcci_rf3 HORIZON 3 METHOD riccati PRECISION float)
bench_variant(hcci_cf3 HORIZON 3 METHOD condensed PRECISION float)
bench_variant(hcci_a3 HORIZON 3 METHOD active_set)
bench_variant(hcci_af3 HORIZON 3 METHOD active_set PRECISION float)
# a bigger network (issue 22, target 4): dense 64 -> LSTM(16) -> dense 64 -> 4 outputs, seeded weights,
# HCCI's interface, N = 10; its loops are recorded with itself (nmpc_bench.cpp, scenario_for)
bench_variant(wide64 HORIZON 10 WIDE 64:16)
bench_variant(wide64_ls8 HORIZON 10 WIDE 64:16 LINE_SEARCH_STEPS 8)  # 8 line-search trials: MINSTEP 47 % -> 20 % of its solves
# time against the horizon
foreach(n IN ITEMS 5 10 20 30 50 100)
  bench_variant(hcci_r${n} HORIZON ${n} METHOD riccati)
endforeach()
foreach(n IN ITEMS 5 10 15 20 30)
  bench_variant(hcci_c${n} HORIZON ${n} METHOD condensed)
endforeach()
foreach(n IN ITEMS 5 10 15 20)
  bench_variant(hcci_a${n} HORIZON ${n} METHOD active_set)
endforeach()

# operation counts: C++ copies of the generated code with counting reals (flop_count.hpp); and C copies of
# their QP, compiled as the generated C, whose kernels nmpc_bench --kernels times one by one (both copies
# end with tests/bench/kernel_hooks.c, the kernels' entry points)
set(BENCH_FLOP_SOURCES "")
set(BENCH_KERNEL_LIBS "")
set(kernel_hooks ${CMAKE_CURRENT_SOURCE_DIR}/kernel_hooks.c)
foreach(name IN ITEMS hcci_r3 hcci_c3 hcci_a3 wide64)
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/nmpcgen_bench_${name})
  set(out ${CMAKE_CURRENT_BINARY_DIR}/flop/${name})
  set(kout ${CMAKE_CURRENT_BINARY_DIR}/kern/${name})
  add_custom_command(OUTPUT ${out}/${name}flop_model.cpp ${out}/${name}flop_qp.cpp ${out}/${name}flop_solver.cpp
                            ${out}/${name}flop_model.h ${out}/${name}flop_qp.h ${out}/${name}flop_solver.h
                            ${out}/${name}flop_config.h
    COMMAND ${CMAKE_COMMAND} -DIN_DIR=${gen} -DNAME=${name} -DOUT_DIR=${out} -DHOOKS=${kernel_hooks} -P ${CMAKE_CURRENT_SOURCE_DIR}/flop_transform.cmake
    DEPENDS ${gen}/${name}_model.c ${gen}/${name}_qp.c ${gen}/${name}_solver.c ${gen}/${name}_model.h ${gen}/${name}_qp.h
            ${gen}/${name}_solver.h ${gen}/${name}_config.h ${CMAKE_CURRENT_SOURCE_DIR}/flop_transform.cmake ${kernel_hooks}
    COMMENT "operation-counting copy of ${name}" VERBATIM)
  add_custom_command(OUTPUT ${kout}/${name}kern_qp.c ${kout}/${name}kern_qp.h ${kout}/${name}kern_config.h ${kout}/${name}kern_model.h
    COMMAND ${CMAKE_COMMAND} -DIN_DIR=${gen} -DNAME=${name} -DOUT_DIR=${kout} -DKIND=kern -DHOOKS=${kernel_hooks} -P ${CMAKE_CURRENT_SOURCE_DIR}/flop_transform.cmake
    DEPENDS ${gen}/${name}_qp.c ${gen}/${name}_qp.h ${gen}/${name}_config.h ${gen}/${name}_model.h ${CMAKE_CURRENT_SOURCE_DIR}/flop_transform.cmake ${kernel_hooks}
    COMMENT "kernel-timing copy of ${name}'s QP" VERBATIM)
  add_library(bench_kern_${name} STATIC ${kout}/${name}kern_qp.c)
  target_include_directories(bench_kern_${name} PRIVATE ${kout} ${gen})
  set_target_properties(bench_kern_${name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  target_compile_options(bench_kern_${name} PRIVATE ${bench_c_flags})
  add_dependencies(bench_kern_${name} bench_${name})
  list(APPEND BENCH_KERNEL_LIBS bench_kern_${name})
  string(TOUPPER ${name} NAME_UPPER)
  set(NAME ${name})
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/flop_adapter.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_flop.cpp @ONLY)
  set(srcs ${out}/${name}flop_model.cpp ${out}/${name}flop_qp.cpp ${out}/${name}flop_solver.cpp ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_flop.cpp)
  set_source_files_properties(${srcs} PROPERTIES INCLUDE_DIRECTORIES "${out};${kout};${gen};${CMAKE_CURRENT_SOURCE_DIR}")
  list(APPEND BENCH_FLOP_SOURCES ${srcs})
endforeach()
# the machine's multiply-add rate, compiled as the generated C is (its flags, no FMA contraction)
add_library(bench_simd_rate STATIC simd_rate.c)
target_compile_options(bench_simd_rate PRIVATE ${bench_c_flags} -ffp-contract=off)
set_source_files_properties(${BENCH_FLOP_SOURCES} PROPERTIES COMPILE_OPTIONS "-O1;-w")

add_executable(nmpc_bench nmpc_bench.cpp ${BENCH_ADAPTERS} ${BENCH_FLOP_SOURCES})
target_include_directories(nmpc_bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/adapters)
target_link_libraries(nmpc_bench PRIVATE ${BENCH_LIBS} ${BENCH_KERNEL_LIBS} bench_simd_rate benchmark::benchmark nlohmann_json::nlohmann_json)
# what the benchmark prints about the build (a header: the texts hold parentheses and quotes)
file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/adapters/bench_config.h CONTENT
"#define NMPCGEN_BENCH_SPEC \"${HCCI_SPEC}\"
#define NMPCGEN_BENCH_NMPCGEN \"$<TARGET_FILE:nmpcgen>\"
#define NMPCGEN_BENCH_CC \"${CMAKE_C_COMPILER}\"
#define NMPCGEN_BENCH_COMPILER \"${CMAKE_C_COMPILER_ID} ${CMAKE_C_COMPILER_VERSION} (${CMAKE_C_COMPILER})\"
#define NMPCGEN_BENCH_C_FLAGS_TEXT \"${bench_c_flags_text}\"
#define NMPCGEN_BENCH_CXX_FLAGS_TEXT \"${bench_cxx_flags_text}\"
")

# the bigger network's generated solver against the reference (nmpcgen verify) at N = 3: PASS. At the
# benchmark's N = 10 its model and Jacobians agree to 4e-14 but its QP solutions differ from the
# reference's interior point by 8e-5 (interior points) / 2e-3 (active set), over verify's 1e-5 (tuned on
# N = 3); HCCI's own network at N = 10 fails verify's closed-loop test as well (5.6e-4 > 2e-4).
add_test(NAME verify_wide64_n3 COMMAND sh -c "'$<TARGET_FILE:bench_spec_variant>' --in '${HCCI_SPEC}' --out '${CMAKE_CURRENT_BINARY_DIR}/specs/wide64_n3.json' --name wide64_n3 --wide 64:16 && '$<TARGET_FILE:nmpcgen>' verify '${CMAKE_CURRENT_BINARY_DIR}/specs/wide64_n3.json' --scenarios 4")
set_tests_properties(verify_wide64_n3 PROPERTIES PASS_REGULAR_EXPRESSION "verify: PASS" TIMEOUT 300)

add_test(NAME nmpc_bench_smoke COMMAND nmpc_bench --smoke --benchmark_min_time=0.001)
set_tests_properties(nmpc_bench_smoke PROPERTIES TIMEOUT 600)

# the deterministic closed-loop driver (tests/bench/loop_driver.sh, docs/performance.md "Instruction
# counts"): it must keep building against the generated sources and close the loop
add_test(NAME loop_driver_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/loop_driver.sh 20 0)
set_tests_properties(loop_driver_smoke PROPERTIES ENVIRONMENT "BUILD=${PROJECT_BINARY_DIR}"
                     PASS_REGULAR_EXPRESSION "SUCCESS [0-9]+ of 20" TIMEOUT 300)
# The interior-point loops hold their reference (tests/bench/loop_holds.sh), 1000 cycles, 4 noise seeds:
# settled IMEP RMSE <= 0.02 bar (the measurement noise alone leaves 0.005 bar; a loop that lost the
# plant read 0.36-1.08 bar) and at least 995 feedbacks (RTI) / 950 solves (SQP: 973-976 measured, the rest
# at the SQP iteration limit) with SUCCESS. With mu's target at the float tolerance of 1e-4 instead of
# 1e-6, 3 of these 4 RTI seeds lost the plant (docs/performance.md, "float builds"); before the heavy
# rows entered the Riccati factor orthogonally, 11 of 300 feedbacks failed.
# RTI as the spec configures it (2 advanced-step iterations, the trust region of
# mpc.solver.rti_input_step_limit and the acceptance test; docs/formulation.md "Warm start and shift"):
# IMEP steps between 3 and 5 bar. Classic RTI without the limit and the test lost the plant for tens of
# cycles at every seed (settled IMEP RMSE 1.0-1.7 bar, the fuel at a bound in 50-128 of 1000 cycles).
# Since the spec's NOx weight is 0.9-1.0 (docs/hcci.md section 4) the optimum itself trades IMEP for NOx
# at 5 bar: 0.1468-0.1471 bar settled on seeds 1-4 in double and float, a property of the cost and not a
# lost loop. Bound 0.16 bar: 9 % above that, far below a lost loop.
# Double with the spec's QP method (the active set) and float with the Riccati method.
add_test(NAME loop_holds_rti_imep_3_to_5
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/loop_holds.sh 0.16 995 "1 2 3 4" 1000 1)
add_test(NAME loop_holds_float_riccati_rti_imep_3_to_5
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/loop_holds.sh 0.16 995 "1 2 3 4" --precision float --qp-method riccati 1000 1)
set_tests_properties(loop_holds_rti_imep_3_to_5 loop_holds_float_riccati_rti_imep_3_to_5 PROPERTIES
                     ENVIRONMENT "BUILD=${PROJECT_BINARY_DIR};LOOP_DRIVER_IMEP=3.0 5.0" TIMEOUT 300)
# (default IMEP levels: settled 0.0395-0.0407 bar, RTI and SQP, with the NOx weight of 0.9-1.0, the same cost
# trade-off; bound 0.045 for RTI and SQP alike)
foreach(method riccati condensed)
  add_test(NAME loop_holds_float_${method}_rti
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/loop_holds.sh 0.045 995 "1 2 3 4" --precision float --qp-method ${method} 1000 1)
  add_test(NAME loop_holds_float_${method}_sqp
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/loop_holds.sh 0.045 950 "1 2 3 4" --precision float --qp-method ${method} 1000 0)
  set_tests_properties(loop_holds_float_${method}_rti loop_holds_float_${method}_sqp PROPERTIES
                       ENVIRONMENT "BUILD=${PROJECT_BINARY_DIR}" TIMEOUT 300)
endforeach()
