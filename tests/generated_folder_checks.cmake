# The generated folder as a user gets it:
#  1. the algorithm sources (nmpc_*) of two different specs are byte-identical to solver/, and complete;
#  2. the generated example builds with the folder's own CMakeLists.txt and runs one step;
#  3. two solvers (hcci and rqrf3: other sizes, float, Riccati) link into one program whose one file
#     includes both headers (tests/solver/two_solvers.c), under the strict warnings, and both run.
# cmake -DNMPCGEN=<nmpcgen> -DSOURCE=<repo> -DSECOND_SPEC=<rqrf3.json> -DWORK=<dir> -P generated_folder_checks.cmake
cmake_minimum_required(VERSION 3.25)
file(REMOVE_RECURSE ${WORK})
set(dirs ${WORK}/hcci ${WORK}/rqrf3)
execute_process(COMMAND ${NMPCGEN} generate ${SOURCE}/specs/hcci.json -o ${WORK}/hcci -q RESULT_VARIABLE rc1)
execute_process(COMMAND ${NMPCGEN} generate ${SECOND_SPEC} -o ${WORK}/rqrf3 -q RESULT_VARIABLE rc2)
if(NOT rc1 EQUAL 0 OR NOT rc2 EQUAL 0)
  message(FATAL_ERROR "generation failed")
endif()

file(GLOB algorithm RELATIVE ${SOURCE}/solver ${SOURCE}/solver/*)
foreach(dir IN LISTS dirs)
  file(GLOB copies RELATIVE ${dir} ${dir}/nmpc_*)
  if(NOT "${copies}" STREQUAL "${algorithm}")
    message(FATAL_ERROR "${dir} holds the algorithm sources [${copies}], solver/ has [${algorithm}]")
  endif()
  foreach(f IN LISTS algorithm)
    file(SHA256 ${dir}/${f} a)
    file(SHA256 ${SOURCE}/solver/${f} b)
    if(NOT a STREQUAL b)
      message(FATAL_ERROR "${dir}/${f} differs from solver/${f}")
    endif()
  endforeach()
endforeach()
list(LENGTH algorithm n)
message(STATUS "${n} algorithm sources, byte-identical in both folders and in solver/")

execute_process(COMMAND ${CMAKE_COMMAND} -S ${WORK}/hcci -B ${WORK}/hcci/build -DCMAKE_BUILD_TYPE=Release
                        -DCMAKE_C_FLAGS=-Wall\ -Wextra\ -Wpedantic\ -Werror
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(rc EQUAL 0)
  execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK}/hcci/build RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
endif()
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the generated folder's CMakeLists.txt does not build the example:\n${out}")
endif()
execute_process(COMMAND ${WORK}/hcci/build/hcci_example RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
message(STATUS "hcci_example:\n${out}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "hcci_example failed (${rc})")
endif()

set(srcs ${SOURCE}/tests/solver/two_solvers.c)
set(names hcci rqrf3)
foreach(dir name IN ZIP_LISTS dirs names)
  list(APPEND srcs ${dir}/${name}_model.c ${dir}/${name}_qp.c ${dir}/${name}_solver.c)
endforeach()
execute_process(COMMAND cc -std=c99 -O2 -Wall -Wextra -Wpedantic -Werror -I${WORK}/hcci -I${WORK}/rqrf3 ${srcs}
                        -o ${WORK}/two_solvers -lm
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "two solvers do not build into one program:\n${out}")
endif()
execute_process(COMMAND ${WORK}/two_solvers RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
message(STATUS "two_solvers:\n${out}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "two_solvers failed (${rc})")
endif()
