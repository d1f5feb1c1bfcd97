# HCCI engine plant simulator, excitation and data collection (examples/hcci/plant).
# Included from the top level with add_subdirectory(examples/hcci/plant); the top level provides
# C++17, enable_testing(), find_package(GTest REQUIRED) and include(GoogleTest).

set(HCCI_PLANT_WARNINGS -Wall -Wextra)
# The plant is simulated for 10^5..10^6 cycles in tests and data collection: optimise even when no
# build type is chosen.
set(HCCI_PLANT_OPT $<$<CONFIG:>:-O2>)

add_library(hcci_plant STATIC hcci_plant.cpp excitation.cpp)
target_include_directories(hcci_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(hcci_plant PUBLIC cxx_std_17)
target_compile_options(hcci_plant PRIVATE ${HCCI_PLANT_WARNINGS} ${HCCI_PLANT_OPT})

add_executable(hcci_collect_data collect_data.cpp)
target_link_libraries(hcci_collect_data PRIVATE hcci_plant)
target_compile_options(hcci_collect_data PRIVATE ${HCCI_PLANT_WARNINGS} ${HCCI_PLANT_OPT})

add_executable(hcci_plant_speed plant_speed.cpp)
target_link_libraries(hcci_plant_speed PRIVATE hcci_plant)
target_compile_options(hcci_plant_speed PRIVATE ${HCCI_PLANT_WARNINGS} ${HCCI_PLANT_OPT})

add_executable(hcci_plant_tests test_plant.cpp)
target_link_libraries(hcci_plant_tests PRIVATE hcci_plant GTest::gtest_main)
target_compile_options(hcci_plant_tests PRIVATE ${HCCI_PLANT_WARNINGS} ${HCCI_PLANT_OPT})
gtest_discover_tests(hcci_plant_tests DISCOVERY_TIMEOUT 60)

# The Python module hcci_plant (pybind11, python_plant.cpp), for closed loops in Python against a generated
# solver's module (docs/bindings.md). Built for Debian's /usr/bin/python3 (the one with numpy) when pybind11
# is installed; without it, and outside CI, the Python binding tests are skipped.
find_program(HCCI_PLANT_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(HCCI_PLANT_PYTHON3 AND NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE ${HCCI_PLANT_PYTHON3})
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
if(Python3_FOUND)
  find_package(pybind11 CONFIG)
endif()
if(Python3_FOUND AND pybind11_FOUND)
  set_target_properties(hcci_plant PROPERTIES POSITION_INDEPENDENT_CODE ON)
  pybind11_add_module(hcci_plant_python MODULE NO_EXTRAS python_plant.cpp)
  set_target_properties(hcci_plant_python PROPERTIES OUTPUT_NAME hcci_plant)
  target_link_libraries(hcci_plant_python PRIVATE hcci_plant)
  target_compile_options(hcci_plant_python PRIVATE ${HCCI_PLANT_WARNINGS})
endif()
