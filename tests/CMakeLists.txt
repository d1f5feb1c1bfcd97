# Tests. Generated C for test specs is produced at build time by the nmpcgen binary just built, then
# compiled into the test executables through one adapter per spec (support/model_adapter.cpp.in).
find_program(PYTHON3_DEBIAN NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
set(NMPCGEN_TEST_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(NMPCGEN_MODEL_FILES _model.c _model.h)
file(MAKE_DIRECTORY ${NMPCGEN_TEST_GEN}/specs)

add_executable(random_spec support/random_spec.cpp)
target_link_libraries(random_spec PRIVATE nlohmann_json::nlohmann_json)

# nmpcgen_test_model(<name> <spec> [GENERATED_DIR dir]): generate C for <spec> (or use an existing folder)
# and append the sources + adapter to NMPCGEN_TEST_MODEL_SOURCES.
set(NMPCGEN_TEST_MODEL_SOURCES "")
function(nmpcgen_test_model name spec)
  cmake_parse_arguments(A "" "GENERATED_DIR;DEPENDS" "" ${ARGN})
  if(A_GENERATED_DIR)
    set(dir ${A_GENERATED_DIR})
  else()
    set(dir ${NMPCGEN_TEST_GEN}/${name})
    set(outputs "")
    foreach(s IN LISTS NMPCGEN_MODEL_FILES)
      list(APPEND outputs ${dir}/${name}${s})
    endforeach()
    add_custom_command(OUTPUT ${outputs}
      COMMAND nmpcgen generate ${spec} -o ${dir} -q
      DEPENDS nmpcgen ${spec} ${A_DEPENDS}
      COMMENT "nmpcgen generate ${name}" VERBATIM)
  endif()
  set(NAME ${name})
  string(TOUPPER ${name} NAME_UPPER)
  set(SPEC ${spec})
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/support/model_adapter.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_adapter.cpp @ONLY)
  set(srcs ${dir}/${name}_model.c ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_adapter.cpp)
  set_source_files_properties(${dir}/${name}_model.c PROPERTIES INCLUDE_DIRECTORIES ${dir})
  set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_adapter.cpp PROPERTIES INCLUDE_DIRECTORIES "${dir};${CMAKE_CURRENT_SOURCE_DIR}/support")
  set(NMPCGEN_TEST_MODEL_SOURCES ${NMPCGEN_TEST_MODEL_SOURCES} ${srcs} PARENT_SCOPE)
endfunction()

# Random networks: double with one and two LSTM layers, float ("name;seed;LSTM layers;precision"); then
# fixed structures for the Jacobian's re-seeding (generator/model_ir.cpp, choose_reseed): an LSTM last,
# first, alone, two LSTMs, two with one last, a narrow dense layer after the LSTM ("name;seed;layers;
# precision", random_spec --layers; the last width is the output count); and networks with piecewise-linear
# (ReLU/linear) blocks for the Jacobian cache (model_ir.cpp, choose_cached_blocks): both blocks with a
# two-word key, in double and float, the lead block alone, a block of linear layers only (no ReLU bit),
# the trail block alone.
set(RANDOM_SPECS "")
foreach(cfg IN ITEMS "rd1;1;1;double" "rd2;2;1;double" "rd3;3;1;double" "rd4;4;1;double" "rd5;5;1;double" "rd6;6;1;double"
                     "rdl1;11;2;double" "rdl2;12;2;double" "rdl3;13;2;double"
                     "rf1;21;1;float" "rf2;22;1;float" "rfl1;23;2;float"
                     "rs_lstm_last;31;dense:7,lstm:0;double" "rs_lstm_first;32;lstm:5,dense:9,dense:0;double"
                     "rs_lstm_only;33;lstm:0;double" "rs_two_lstm;34;dense:6,lstm:4,dense:5,lstm:3,dense:8,dense:0;double"
                     "rs_two_lstm_last;35;lstm:5,dense:6,lstm:0;double" "rs_narrow;36;dense:8,lstm:6,dense:9,dense:2,dense:12,dense:0;double"
                     "rsf_lstm_last;37;dense:7,lstm:0;float" "rsf_narrow;38;dense:8,lstm:6,dense:9,dense:2,dense:12,dense:0;float"
                     "rs_pl_blocks;39;dense:20:relu,dense:24:relu,dense:6:linear,lstm:3,dense:10:relu,dense:0:linear;double"
                     "rsf_pl_blocks;40;dense:20:relu,dense:24:relu,dense:6:linear,lstm:3,dense:10:relu,dense:0:linear;float"
                     "rs_pl_lead_only;41;dense:9:relu,lstm:4,dense:7:tanh,dense:0:linear;double"
                     "rs_pl_linear;42;dense:5:linear,lstm:3,dense:0:linear;double"
                     "rs_pl_trail_only;43;dense:6:tanh,lstm:4,dense:12:relu,dense:8:relu,dense:0:relu;double")
  list(GET cfg 0 name)
  list(GET cfg 1 seed)
  list(GET cfg 2 structure)
  list(GET cfg 3 prec)
  if(structure MATCHES ":")
    set(structure_args --layers ${structure})
  else()
    set(structure_args --lstm ${structure})
  endif()
  set(spec ${NMPCGEN_TEST_GEN}/specs/${name}.json)
  add_custom_command(OUTPUT ${spec}
    COMMAND random_spec --seed ${seed} --name ${name} --precision ${prec} ${structure_args} --out ${spec}
    DEPENDS random_spec VERBATIM)
  nmpcgen_test_model(${name} ${spec})
  list(APPEND RANDOM_SPECS ${spec})
endforeach()

# PyTorch as an independent oracle: a torch model exported with its own forward pass as test vectors.
set(TORCH_SPEC ${NMPCGEN_TEST_GEN}/specs/torch_oracle.json)
add_custom_command(OUTPUT ${TORCH_SPEC}
  COMMAND ${PYTHON3_DEBIAN} ${CMAKE_CURRENT_SOURCE_DIR}/python/make_torch_oracle_spec.py ${TORCH_SPEC}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/make_torch_oracle_spec.py ${PROJECT_SOURCE_DIR}/generator/importers/torch_to_spec.py
  VERBATIM)
nmpcgen_test_model(torch_oracle ${TORCH_SPEC})

# The committed output for the repository's specs, compiled as committed.
file(GLOB REPO_SPECS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/specs/*.json)
list(FILTER REPO_SPECS EXCLUDE REGEX "\\.schema\\.json$")
foreach(spec IN LISTS REPO_SPECS)
  get_filename_component(name ${spec} NAME_WE)
  if(EXISTS ${PROJECT_SOURCE_DIR}/generated/${name}/${name}_model.c)
    nmpcgen_test_model(${name} ${spec} GENERATED_DIR ${PROJECT_SOURCE_DIR}/generated/${name})
  endif()
endforeach()

# OCP specs (random networks with an mpc section) for horizons 1..30: their QP and solver code.
set(NMPCGEN_TEST_QP_SOURCES "")
function(nmpcgen_test_ocp name spec)
  cmake_parse_arguments(A "" "GENERATED_DIR" "" ${ARGN})
  set(files _model.c _model.h _qp.c _qp.h _solver.c _solver.h)
  if(A_GENERATED_DIR)
    set(dir ${A_GENERATED_DIR})
  else()
    set(dir ${NMPCGEN_TEST_GEN}/ocp_${name})
    set(outputs "")
    foreach(s IN LISTS files)
      list(APPEND outputs ${dir}/${name}${s})
    endforeach()
    add_custom_command(OUTPUT ${outputs}
      COMMAND nmpcgen generate ${spec} -o ${dir} -q
      DEPENDS nmpcgen ${spec} COMMENT "nmpcgen generate ${name} (solver)" VERBATIM)
  endif()
  set(NAME ${name})
  string(TOUPPER ${name} NAME_UPPER)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/support/qp_adapter.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_qp_adapter.cpp @ONLY)
  set(srcs ${dir}/${name}_qp.c ${CMAKE_CURRENT_BINARY_DIR}/adapters/${name}_qp_adapter.cpp)
  set_source_files_properties(${srcs} PROPERTIES INCLUDE_DIRECTORIES "${dir};${CMAKE_CURRENT_SOURCE_DIR}/support")
  set(NMPCGEN_TEST_QP_SOURCES ${NMPCGEN_TEST_QP_SOURCES} ${srcs} PARENT_SCOPE)
endfunction()

set(OCP_SPECS "")
foreach(cfg IN ITEMS "rq1;41;1;double" "rq2;42;2;double" "rq3;43;3;double" "rq5;45;5;double" "rq10;50;10;double"
                     "rq20;60;20;double" "rq30;70;30;double" "rqf3;71;3;float")
  list(GET cfg 0 name)
  list(GET cfg 1 seed)
  list(GET cfg 2 horizon)
  list(GET cfg 3 prec)
  set(spec ${NMPCGEN_TEST_GEN}/specs/${name}.json)
  add_custom_command(OUTPUT ${spec}
    COMMAND random_spec --seed ${seed} --name ${name} --precision ${prec} --lstm 1 --horizon ${horizon} --out ${spec}
    DEPENDS random_spec VERBATIM)
  nmpcgen_test_ocp(${name} ${spec})
  list(APPEND OCP_SPECS ${spec})
endforeach()
foreach(spec IN LISTS REPO_SPECS)
  get_filename_component(name ${spec} NAME_WE)
  if(EXISTS ${PROJECT_SOURCE_DIR}/generated/${name}/${name}_qp.c)
    nmpcgen_test_ocp(${name} ${spec} GENERATED_DIR ${PROJECT_SOURCE_DIR}/generated/${name})
  endif()
endforeach()

# The algorithm sources of solver/ without a spec: each QP method in double and float, configured by
# hand (tests/solver/instance_*.in, a one-state linear model). Their QPs join qp_tests; their SQP runs in
# solver_source_tests. The C compiles under the strict warnings of the generated code.
set(SOLVER_INSTANCE_SOURCES "")
foreach(cfg IN ITEMS "tsr;NMPC_QP_RICCATI;riccati;double;0" "tsc;NMPC_QP_CONDENSED;condensed;double;0"
                     "tsa;NMPC_QP_ACTIVE_SET;active_set;double;0" "tsrf;NMPC_QP_RICCATI;riccati;float;1"
                     "tscf;NMPC_QP_CONDENSED;condensed;float;1" "tsaf;NMPC_QP_ACTIVE_SET;active_set;float;1")
  list(GET cfg 0 NAME)
  list(GET cfg 1 METHOD)
  list(GET cfg 2 METHOD_NAME)
  list(GET cfg 3 REAL)
  list(GET cfg 4 IS_FLOAT)
  string(TOUPPER ${NAME} NAME_UPPER)
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/solver_instances/${NAME})
  foreach(part config.h qp.h solver.h qp.c solver.c)
    string(REPLACE "." ";" p "${part}")
    list(GET p 0 stem)
    list(GET p 1 ext)
    configure_file(${CMAKE_CURRENT_SOURCE_DIR}/solver/instance_${stem}.${ext}.in ${dir}/${NAME}_${part} @ONLY)
  endforeach()
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/solver/instance_adapter.cpp.in ${dir}/${NAME}_adapter.cpp @ONLY)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/support/qp_adapter.cpp.in ${dir}/${NAME}_qp_adapter.cpp @ONLY)
  set(csrcs ${dir}/${NAME}_qp.c ${dir}/${NAME}_solver.c)
  set_source_files_properties(${csrcs} ${dir}/${NAME}_adapter.cpp ${dir}/${NAME}_qp_adapter.cpp PROPERTIES
    INCLUDE_DIRECTORIES "${dir};${PROJECT_SOURCE_DIR}/solver;${CMAKE_CURRENT_SOURCE_DIR}/support;${CMAKE_CURRENT_SOURCE_DIR}/solver")
  set_source_files_properties(${csrcs} PROPERTIES COMPILE_OPTIONS "-Wall;-Wextra;-Wpedantic;-Werror")
  list(APPEND SOLVER_INSTANCE_SOURCES ${csrcs} ${dir}/${NAME}_adapter.cpp)
  list(APPEND NMPCGEN_TEST_QP_SOURCES ${dir}/${NAME}_qp.c ${dir}/${NAME}_qp_adapter.cpp)
endforeach()
add_executable(solver_source_tests solver/test_solver_sources.cpp ${SOLVER_INSTANCE_SOURCES})
target_include_directories(solver_source_tests PRIVATE solver)
target_link_libraries(solver_source_tests PRIVATE GTest::gtest_main m)
gtest_discover_tests(solver_source_tests DISCOVERY_TIMEOUT 60)

add_executable(qp_tests test_qp.cpp ${NMPCGEN_TEST_QP_SOURCES})
target_include_directories(qp_tests PRIVATE support)
target_link_libraries(qp_tests PRIVATE Eigen3::Eigen GTest::gtest_main m)
gtest_discover_tests(qp_tests DISCOVERY_TIMEOUT 60)

add_executable(model_tests
  test_model_vs_reference.cpp
  test_jacobians.cpp
  test_observer.cpp
  ${NMPCGEN_TEST_MODEL_SOURCES})
target_include_directories(model_tests PRIVATE support)
target_link_libraries(model_tests PRIVATE nmpcgen_generation GTest::gtest_main m)
target_compile_definitions(model_tests PRIVATE NMPCGEN_TORCH_SPEC="${TORCH_SPEC}")
gtest_discover_tests(model_tests DISCOVERY_TIMEOUT 60)

add_executable(spec_tests test_spec_validation.cpp test_generator_output.cpp)
target_link_libraries(spec_tests PRIVATE nmpcgen_generation GTest::gtest_main)
target_compile_definitions(spec_tests PRIVATE NMPCGEN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               NMPCGEN_BINARY="$<TARGET_FILE:nmpcgen>")
gtest_discover_tests(spec_tests DISCOVERY_TIMEOUT 60)

# Generated C compiles warning-free as C99 with gcc and clang, and as C++; no heap or stdio symbols.
set(STRICT_SPECS ${RANDOM_SPECS} ${OCP_SPECS} ${TORCH_SPEC} ${REPO_SPECS})
add_test(NAME generated_c_strict_compile
  COMMAND ${CMAKE_COMMAND} -DNMPCGEN=$<TARGET_FILE:nmpcgen> "-DSPECS=${STRICT_SPECS}" -DWORK=${CMAKE_CURRENT_BINARY_DIR}/strict
          -P ${CMAKE_CURRENT_SOURCE_DIR}/strict_compile.cmake)
set_tests_properties(generated_c_strict_compile PROPERTIES TIMEOUT 600)

# generated/ is what the current generator writes for specs/.
add_test(NAME generated_folder_is_fresh
  COMMAND ${CMAKE_COMMAND} -DNMPCGEN=$<TARGET_FILE:nmpcgen> -DSOURCE=${PROJECT_SOURCE_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/fresh
          -P ${CMAKE_CURRENT_SOURCE_DIR}/check_generated_fresh.cmake)

# Every spec in the repository (and the test specs) is valid against the JSON Schema.
add_test(NAME specs_match_json_schema
  COMMAND ${PYTHON3_DEBIAN} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_schema.py ${PROJECT_SOURCE_DIR}/specs/nmpcgen-spec.schema.json
          ${REPO_SPECS} ${RANDOM_SPECS} ${OCP_SPECS} ${TORCH_SPEC})

# The torch importer: parameter count of the paper's structure, and round trip through the generator.
add_test(NAME torch_importer
  COMMAND ${PYTHON3_DEBIAN} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_torch_importer.py $<TARGET_FILE:nmpcgen>)

# The ONNX importer: torch.onnx.export of the HCCI shape (and of every activation, 2 stacked LSTMs) gives the
# torch importer's network and outputs; hand-built tf2onnx/MATLAB layouts match numpy; malformed models refused.
add_test(NAME onnx_importer
  COMMAND ${PYTHON3_DEBIAN} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_onnx_importer.py $<TARGET_FILE:nmpcgen>)

# The reference NMPC solver (Eigen + AutoDiff + SuiteSparse): its QPs satisfy their KKT conditions, and
# its SQP converges on the HCCI spec to a point that satisfies the NLP's KKT conditions.
# The reference solver's tests pin their numbers on a fixed network: the paper's HCCI structure with the
# importer's seeded untrained weights (torch_to_spec.py --demo-hcci, seed 0), not on specs/hcci.json,
# which changes whenever the example is retrained.
set(HCCI_TEST_SPEC ${NMPCGEN_TEST_GEN}/specs/hcci_untrained.json)
add_custom_command(OUTPUT ${HCCI_TEST_SPEC}
  COMMAND ${PYTHON3_DEBIAN} ${PROJECT_SOURCE_DIR}/generator/importers/torch_to_spec.py --demo-hcci ${HCCI_TEST_SPEC} --seed 0
  DEPENDS ${PROJECT_SOURCE_DIR}/generator/importers/torch_to_spec.py VERBATIM)
add_custom_target(hcci_test_spec DEPENDS ${HCCI_TEST_SPEC})
add_executable(reference_solver_tests test_reference_solver.cpp test_merit_line_search.cpp)
add_dependencies(reference_solver_tests hcci_test_spec)
target_link_libraries(reference_solver_tests PRIVATE nmpcgen_reference GTest::gtest_main)
target_compile_definitions(reference_solver_tests PRIVATE NMPCGEN_SOURCE_DIR="${PROJECT_SOURCE_DIR}" NMPCGEN_HCCI_TEST_SPEC="${HCCI_TEST_SPEC}")
gtest_discover_tests(reference_solver_tests DISCOVERY_TIMEOUT 60)

# nmpcgen verify: generated solver against the reference solver (Eigen + SuiteSparse)
add_test(NAME verify_hcci_committed COMMAND nmpcgen verify ${PROJECT_SOURCE_DIR}/specs/hcci.json --generated ${PROJECT_SOURCE_DIR}/generated/hcci)
set_tests_properties(verify_hcci_committed PROPERTIES PASS_REGULAR_EXPRESSION "verify: PASS" TIMEOUT 300)
foreach(name IN ITEMS rq1 rq3 rq10 rq30 rqf3)
  add_test(NAME verify_${name} COMMAND nmpcgen verify ${NMPCGEN_TEST_GEN}/specs/${name}.json --scenarios 8)
  set_tests_properties(verify_${name} PROPERTIES PASS_REGULAR_EXPRESSION "verify: PASS" TIMEOUT 300)
endforeach()
add_test(NAME verify_detects_tampering
  COMMAND ${CMAKE_COMMAND} -DNMPCGEN=$<TARGET_FILE:nmpcgen> -DSOURCE=${PROJECT_SOURCE_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/tampered
          -P ${CMAKE_CURRENT_SOURCE_DIR}/verify_detects_tampering.cmake)

# ---- performance (docs/performance.md) ----
# nmpc_bench: Google Benchmark + latency distributions of the generated HCCI solver (tests/bench/)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()

# A C driver (support/<kind>_driver.c.in, @NAME@ and @NAME_UPPER@ filled in) linked with the generated
# solver <name> in <dir>: the executable <kind>_<name> and its test of the same name.
function(nmpcgen_solver_driver_test kind name dir)
  string(TOUPPER ${name} NAME_UPPER)
  set(NAME ${name})
  set(src ${CMAKE_CURRENT_BINARY_DIR}/${kind}/${kind}_${name}.c)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/support/${kind}_driver.c.in ${src} @ONLY)
  add_executable(${kind}_${name} ${src} ${dir}/${name}_model.c ${dir}/${name}_qp.c ${dir}/${name}_solver.c)
  target_include_directories(${kind}_${name} PRIVATE ${dir})
  target_link_libraries(${kind}_${name} PRIVATE m)
  add_test(NAME ${kind}_${name} COMMAND ${kind}_${name})
endfunction()

# No heap at all: the generated solver linked with a malloc/calloc/realloc/free that abort, run through
# SQP and RTI cycles (support/no_heap_driver.c.in); --self-test checks that the replacement is in force.
function(nmpcgen_no_heap_test name dir)
  nmpcgen_solver_driver_test(no_heap ${name} ${dir})
  # must die of SIGABRT (exit status 134 in sh): the replacement malloc is the one that is called
  add_test(NAME no_heap_${name}_self_test COMMAND sh -c "\"$1\" --self-test; test $? -eq 134" sh $<TARGET_FILE:no_heap_${name}>)
endfunction()
nmpcgen_no_heap_test(hcci ${PROJECT_SOURCE_DIR}/generated/hcci)
# the globalisation's recorded adversarial state and the time-bounded mode (support/globalisation_driver.c.in)
nmpcgen_solver_driver_test(globalisation hcci ${PROJECT_SOURCE_DIR}/generated/hcci)

# The random-spec OCP suite: 100 random networks x double and float x every QP method in converged mode
# against the reference solver's multi-start (tests/random_ocp_suite.sh, nmpcgen verify --ocp), in
# four shards that ctest -j runs side by side. Measured: 240 specs took 9 CPU minutes on a machine
# loaded 8-fold (the C compiles dominate), so these 200 take about 7, 3.5 on 2 cores.
foreach(shard RANGE 0 3)
  math(EXPR first "1 + 25 * ${shard}")
  math(EXPR last "25 + 25 * ${shard}")
  add_test(NAME random_ocp_suite_${shard}
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/random_ocp_suite.sh $<TARGET_FILE:nmpcgen> $<TARGET_FILE:random_spec> ${first} ${last} 4)
  set_tests_properties(random_ocp_suite_${shard} PROPERTIES PASS_REGULAR_EXPRESSION "random OCP suite: [0-9]+ specs, 0 failed" TIMEOUT 900)
endforeach()
foreach(name IN ITEMS rq3 rq10 rqf3)
  nmpcgen_no_heap_test(${name} ${NMPCGEN_TEST_GEN}/ocp_${name})
endforeach()

# Every QP method on every horizon: twins of the OCP specs above (same seeds, so the same problems) with
# mpc.solver.qp.method forced to riccati (rqr*), condensed (rqc*) and active_set (rqa*). Their QPs join
# qp_tests (KKT, dense and cross-method checks), and nmpcgen verify compares them against the reference
# solver.
set(NMPCGEN_TEST_QP_SOURCES "")
set(QP_METHOD_SPECS "")
foreach(cfg IN ITEMS "1;41;1;double" "2;42;2;double" "3;43;3;double" "5;45;5;double" "10;50;10;double"
                     "20;60;20;double" "30;70;30;double" "f3;71;3;float")
  list(GET cfg 0 tag)
  list(GET cfg 1 seed)
  list(GET cfg 2 horizon)
  list(GET cfg 3 prec)
  foreach(method IN ITEMS riccati condensed active_set)
    string(SUBSTRING ${method} 0 1 m)
    set(name rq${m}${tag})
    set(spec ${NMPCGEN_TEST_GEN}/specs/${name}.json)
    add_custom_command(OUTPUT ${spec}
      COMMAND random_spec --seed ${seed} --name ${name} --precision ${prec} --lstm 1 --horizon ${horizon} --qp-method ${method} --out ${spec}
      DEPENDS random_spec VERBATIM)
    nmpcgen_test_ocp(${name} ${spec})
    list(APPEND QP_METHOD_SPECS ${spec})
  endforeach()
endforeach()
# rqpl3: ReLU layers around the LSTM, so both of the model's Jacobian-cache blocks (see below)
set(RQPL3_SPEC ${NMPCGEN_TEST_GEN}/specs/rqpl3.json)
add_custom_command(OUTPUT ${RQPL3_SPEC}
  COMMAND random_spec --seed 44 --name rqpl3 --precision double --horizon 3
          --layers dense:12:relu,dense:8:relu,lstm:3,dense:10:relu,dense:0:linear --out ${RQPL3_SPEC}
  DEPENDS random_spec VERBATIM)
nmpcgen_test_ocp(rqpl3 ${RQPL3_SPEC})
list(APPEND QP_METHOD_SPECS ${RQPL3_SPEC})
add_test(NAME verify_rqpl3 COMMAND nmpcgen verify ${RQPL3_SPEC} --scenarios 8)
set_tests_properties(verify_rqpl3 PROPERTIES PASS_REGULAR_EXPRESSION "verify: PASS" TIMEOUT 300)
# The HCCI spec with each interior-point method, double and float (hcci_qr, hcci_qc, hcci_qrf,
# hcci_qcf): QPs recorded from the HCCI loop (tests/data) need its dimensions.
foreach(method IN ITEMS riccati condensed)
  foreach(prec IN ITEMS double float)
    string(SUBSTRING ${method} 0 1 m)
    set(name hcci_q${m})
    if(prec STREQUAL "float")
      set(name ${name}f)
    endif()
    set(spec ${NMPCGEN_TEST_GEN}/specs/${name}.json)
    add_custom_command(OUTPUT ${spec}
      COMMAND bench_spec_variant --in ${PROJECT_SOURCE_DIR}/specs/hcci.json --out ${spec} --name ${name} --qp-method ${method}
              --precision ${prec}
      DEPENDS bench_spec_variant ${PROJECT_SOURCE_DIR}/specs/hcci.json VERBATIM)
    nmpcgen_test_ocp(${name} ${spec})
  endforeach()
endforeach()
target_sources(qp_tests PRIVATE ${NMPCGEN_TEST_QP_SOURCES})
target_link_libraries(qp_tests PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(qp_tests PRIVATE NMPCGEN_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
foreach(name IN ITEMS rqr3 rqc3 rqa3 rqr10 rqc10 rqa10 rqr30 rqc30 rqrf3 rqcf3 rqaf3)
  add_test(NAME verify_${name} COMMAND nmpcgen verify ${NMPCGEN_TEST_GEN}/specs/${name}.json --scenarios 8)
  set_tests_properties(verify_${name} PROPERTIES PASS_REGULAR_EXPRESSION "verify: PASS" TIMEOUT 300)
endforeach()
add_test(NAME qp_method_specs_match_json_schema
  COMMAND ${PYTHON3_DEBIAN} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_schema.py ${PROJECT_SOURCE_DIR}/specs/nmpcgen-spec.schema.json
          ${QP_METHOD_SPECS})
# each method's generated C (double and float) under the strict warning flags, gcc, clang and C++
set(QP_METHOD_STRICT_SPECS "")
foreach(name IN ITEMS rqr3 rqc3 rqa3 rqrf3 rqcf3 rqaf3 rqpl3)
  list(APPEND QP_METHOD_STRICT_SPECS ${NMPCGEN_TEST_GEN}/specs/${name}.json)
endforeach()
add_test(NAME generated_c_strict_compile_qp_methods
  COMMAND ${CMAKE_COMMAND} -DNMPCGEN=$<TARGET_FILE:nmpcgen> "-DSPECS=${QP_METHOD_STRICT_SPECS}" -DWORK=${CMAKE_CURRENT_BINARY_DIR}/strict_qp
          -P ${CMAKE_CURRENT_SOURCE_DIR}/strict_compile.cmake)
set_tests_properties(generated_c_strict_compile_qp_methods PROPERTIES TIMEOUT 600)
# The Jacobian cache changes no number: a solver with it and one without run the same closed loop, and
# every cycle's plan must be equal (support/cache_equivalence_driver.c.in). HCCI (both blocks), an OCP with
# both blocks (rqpl3: ReLU layers around the LSTM) and random networks without or with blocks by chance.
nmpcgen_solver_driver_test(cache_equivalence hcci ${PROJECT_SOURCE_DIR}/generated/hcci)
foreach(name IN ITEMS rqpl3 rq3 rq10 rqf3)
  nmpcgen_solver_driver_test(cache_equivalence ${name} ${NMPCGEN_TEST_GEN}/ocp_${name})
endforeach()

# The model's tanh and sigmoid against long double libm, in double (HCCI) and float
# (support/activation_accuracy_driver.c.in: the driver includes the model's source for its static functions)
function(nmpcgen_activation_accuracy_test name dir)
  string(TOUPPER ${name} NAME_UPPER)
  set(NAME ${name})
  set(src ${CMAKE_CURRENT_BINARY_DIR}/activation_accuracy/activation_accuracy_${name}.c)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/support/activation_accuracy_driver.c.in ${src} @ONLY)
  # the model's source is included, not compiled (other targets compile it): its header as a source
  # makes the target generate it first, OBJECT_DEPENDS recompiles the driver when it changes
  set_source_files_properties(${src} PROPERTIES OBJECT_DEPENDS ${dir}/${name}_model.c)
  add_executable(activation_accuracy_${name} ${src} ${dir}/${name}_model.h)
  target_include_directories(activation_accuracy_${name} PRIVATE ${dir})
  target_link_libraries(activation_accuracy_${name} PRIVATE m)
  add_test(NAME activation_accuracy_${name} COMMAND activation_accuracy_${name})
endfunction()
nmpcgen_activation_accuracy_test(hcci ${PROJECT_SOURCE_DIR}/generated/hcci)
nmpcgen_activation_accuracy_test(rqf3 ${NMPCGEN_TEST_GEN}/ocp_rqf3)

# (and every QP method forced, without the heap)
foreach(name IN ITEMS rqc10 rqr3 rqa3)
  nmpcgen_no_heap_test(${name} ${NMPCGEN_TEST_GEN}/ocp_${name})
endforeach()

# The nmpcgen command against hostile or careless use (issue 23): concurrent runs into one output folder,
# symbolic links and foreign folders, spec size and memory limits, verify's temporary folders.
add_executable(generator_hardening_tests test_generator_hardening.cpp)
target_link_libraries(generator_hardening_tests PRIVATE nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(generator_hardening_tests PRIVATE NMPCGEN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                              NMPCGEN_BINARY="$<TARGET_FILE:nmpcgen>")
add_dependencies(generator_hardening_tests nmpcgen)
gtest_discover_tests(generator_hardening_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)

# the generated folder as a user gets it: verbatim algorithm sources, the example, two solvers in one program
add_test(NAME generated_folder_checks
  COMMAND ${CMAKE_COMMAND} -DNMPCGEN=$<TARGET_FILE:nmpcgen> -DSOURCE=${PROJECT_SOURCE_DIR}
          -DSECOND_SPEC=${NMPCGEN_TEST_GEN}/specs/rqrf3.json -DWORK=${CMAKE_CURRENT_BINARY_DIR}/folder_checks
          -P ${CMAKE_CURRENT_SOURCE_DIR}/generated_folder_checks.cmake)
set_tests_properties(generated_folder_checks PROPERTIES TIMEOUT 300)

# The Debian package (cpack), unpacked into a scratch root: its files and Depends, the unpacked nmpcgen and
# importers, and a user project with find_package(nmpcgen) + nmpcgen_add_solver (tests/install/).
add_test(NAME package_deb_install
  COMMAND ${CMAKE_COMMAND} -DBUILD=${PROJECT_BINARY_DIR} -DSOURCE=${PROJECT_SOURCE_DIR} -DNMPCGEN=$<TARGET_FILE:nmpcgen>
          -DVERSION=${PROJECT_VERSION} -DPYTHON=${PYTHON3_DEBIAN} -DLIBDIR=${CMAKE_INSTALL_LIBDIR}
          -DBUILD_TYPE=${CMAKE_BUILD_TYPE} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package
          -P ${CMAKE_CURRENT_SOURCE_DIR}/install/package_checks.cmake)
set_tests_properties(package_deb_install PROPERTIES TIMEOUT 600)
