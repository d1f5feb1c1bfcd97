# The Cortex-M test image: the generated HCCI solver, the recorded loop's replay (targets/common) and this
# folder's startup code, for QEMU's mps2 boards (targets/README.md, docs/targets.md). Configure with
# toolchain-arm-none-eabi.cmake; the script run_cortex_m_tests.sh does all of it.
#   NMPCGEN_GENERATED_DIR  output of `nmpcgen generate` (float for the single-precision FPUs)
#   REPLAY_DATA            the C file loop_record wrote from the x86-64 build of the same folder
#   TARGET_NAME            the name the image prints (default: NMPCGEN_ARM_CPU)
cmake_minimum_required(VERSION 3.20)
project(nmpcgen_cortex_m C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
# the optimisation of a typical ECU build (-O2; CMake's Release would be -O3, whose unrolling doubles the
# solver's code); NMPCGEN_ARM_OPT=-Os for the smallest code
set(NMPCGEN_ARM_OPT -O2 CACHE STRING "Optimisation flags of the image")
set(CMAKE_C_FLAGS_RELEASE "" CACHE STRING "" FORCE)
set(CMAKE_C_FLAGS_DEBUG "" CACHE STRING "" FORCE)
add_compile_options(${NMPCGEN_ARM_OPT} -g)
if(NOT CMAKE_C_COMPILER MATCHES "arm-none-eabi")
  message(FATAL_ERROR "targets/cortex-m: configure with -DCMAKE_TOOLCHAIN_FILE=toolchain-arm-none-eabi.cmake")
endif()
set(NMPCGEN_GENERATED_DIR "" CACHE PATH "Folder written by `nmpcgen generate` (the hcci spec)")
set(REPLAY_DATA "" CACHE FILEPATH "Recorded loop (written by targets/common/loop_record.c)")
set(TARGET_NAME ${NMPCGEN_ARM_CPU} CACHE STRING "Name the image prints")
foreach(f ${NMPCGEN_GENERATED_DIR}/hcci_solver.c ${REPLAY_DATA})
  if(NOT EXISTS ${f})
    message(FATAL_ERROR "targets/cortex-m: ${f} not found: set NMPCGEN_GENERATED_DIR to the output of "
                        "`nmpcgen generate` for specs/hcci.json and REPLAY_DATA to loop_record's C file")
  endif()
endforeach()
get_filename_component(COMMON ${CMAKE_CURRENT_SOURCE_DIR}/../common ABSOLUTE)

# the generated solver, as a user would compile it: -O2, the float purity warnings as errors, the
# compiler's stack usage and call graph (-fstack-usage, -fcallgraph-info) for the worst stack depth
set(NMPC_WARNINGS -Wall -Wextra -Wpedantic -Werror -Wdouble-promotion -Wfloat-conversion)
add_library(hcci_solver_objs OBJECT ${NMPCGEN_GENERATED_DIR}/hcci_model.c ${NMPCGEN_GENERATED_DIR}/hcci_qp.c
                                    ${NMPCGEN_GENERATED_DIR}/hcci_solver.c)
target_include_directories(hcci_solver_objs PUBLIC ${NMPCGEN_GENERATED_DIR})
target_compile_options(hcci_solver_objs PRIVATE ${NMPC_WARNINGS} -ffp-contract=off -ffunction-sections
                                                -fdata-sections -fstack-usage -fcallgraph-info=su)

add_executable(replay_image.elf startup.c ${COMMON}/replay.c ${REPLAY_DATA})
target_include_directories(replay_image.elf PRIVATE ${COMMON})
target_compile_definitions(replay_image.elf PRIVATE TARGET_NAME="${TARGET_NAME}")
target_compile_options(replay_image.elf PRIVATE ${NMPC_WARNINGS} -ffp-contract=off -ffunction-sections
                                                -fdata-sections -fstack-usage -fcallgraph-info=su
                                                -fno-tree-loop-distribute-patterns)
target_link_libraries(replay_image.elf PRIVATE hcci_solver_objs m)
target_link_options(replay_image.elf PRIVATE -T${CMAKE_CURRENT_SOURCE_DIR}/mps2.ld -Wl,--gc-sections
                                             -Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/replay_image.map)
set_target_properties(replay_image.elf PROPERTIES LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mps2.ld)
