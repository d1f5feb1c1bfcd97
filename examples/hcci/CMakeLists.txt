# HCCI closed loop: the generated NMPC controls the plant simulator (docs_closed_loop.md).
# Included from the top level after examples/hcci/plant; the top level provides C++17, nlohmann_json,
# CLI11, GTest/GoogleTest and nmpcgen_add_solver().

# The spec the solver is generated from. specs/hcci.json holds the committed network; a trained spec
# elsewhere can be tried with -DHCCI_CLOSED_LOOP_SPEC=FILE (its "name" must be "hcci").
set(HCCI_CLOSED_LOOP_SPEC ${PROJECT_SOURCE_DIR}/specs/hcci.json CACHE FILEPATH
    "Spec the HCCI closed-loop solver is generated from")
nmpcgen_add_solver(hcci_closed_loop_solver SPEC ${HCCI_CLOSED_LOOP_SPEC} NAME hcci)

set(HCCI_CL_WARNINGS -Wall -Wextra)

# The loop itself, shared by the executable and the tests so that both run the same code.
add_library(hcci_closed_loop_core STATIC closed_loop_core.cpp)
target_include_directories(hcci_closed_loop_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hcci_closed_loop_core PUBLIC hcci_closed_loop_solver hcci_plant nlohmann_json::nlohmann_json)
target_compile_features(hcci_closed_loop_core PUBLIC cxx_std_17)
target_compile_options(hcci_closed_loop_core PRIVATE ${HCCI_CL_WARNINGS})
# Defaults of --spec and --training-report: absolute paths of this build, not of the sources' checkout.
target_compile_definitions(hcci_closed_loop_core PUBLIC
  HCCI_CL_DEFAULT_SPEC="${HCCI_CLOSED_LOOP_SPEC}"
  HCCI_CL_DEFAULT_TRAINING_REPORT="${CMAKE_CURRENT_SOURCE_DIR}/training/training_report.json")

add_executable(hcci_closed_loop closed_loop.cpp)
target_link_libraries(hcci_closed_loop PRIVATE hcci_closed_loop_core CLI11::CLI11)
target_compile_options(hcci_closed_loop PRIVATE ${HCCI_CL_WARNINGS})

# Tests: short closed-loop runs (bounds, statuses, plan consistency), the executable's outputs and
# command-line errors, the plots, and the paper's performance goal once the spec is trained.
find_program(HCCI_CL_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT HCCI_CL_PYTHON3)
  set(HCCI_CL_PYTHON3 "")
endif()
add_executable(hcci_closed_loop_tests test_closed_loop.cpp)
target_link_libraries(hcci_closed_loop_tests PRIVATE hcci_closed_loop_core GTest::gtest_main)
target_compile_options(hcci_closed_loop_tests PRIVATE ${HCCI_CL_WARNINGS})
target_compile_definitions(hcci_closed_loop_tests PRIVATE
  HCCI_CL_BINARY="$<TARGET_FILE:hcci_closed_loop>"
  HCCI_CL_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot_closed_loop.py"
  HCCI_CL_PYTHON="${HCCI_CL_PYTHON3}"
  HCCI_CL_THRESHOLDS="${CMAKE_CURRENT_SOURCE_DIR}/performance_thresholds.json")
add_dependencies(hcci_closed_loop_tests hcci_closed_loop)
gtest_discover_tests(hcci_closed_loop_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# The training pipeline end to end in seconds: a short data set, a few epochs, 2260 parameters, the
# exported spec accepted by nmpcgen check, reproducible with the seed.
find_program(HCCI_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(HCCI_PYTHON3)
  add_test(NAME hcci_training_smoke
    COMMAND ${HCCI_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/training/test_training_smoke.py
            $<TARGET_FILE:hcci_collect_data> $<TARGET_FILE:nmpcgen>)
  set_tests_properties(hcci_training_smoke PROPERTIES TIMEOUT 300 PASS_REGULAR_EXPRESSION "PASS")
endif()
