# nmpcgen_add_solver(<target> SPEC <spec.json> [PRECISION_FLAGS ...])
# Generates the C sources for <spec.json> at build time with the nmpcgen binary of this build and defines
# a static library <target> from them (C99, POSIX phase timers on), with the include folder attached.
# The generated name prefix is the spec's "name"; the compiled files are <name>_model.c, _qp.c, _solver.c
# (they include the algorithm sources nmpc_*.c of the same folder).
function(nmpcgen_add_solver target)
  cmake_parse_arguments(A "" "SPEC;NAME" "" ${ARGN})
  if(NOT A_SPEC OR NOT A_NAME)
    message(FATAL_ERROR "nmpcgen_add_solver(${target}): SPEC and NAME (the spec's name) are required")
  endif()
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/nmpcgen_${target})
  set(srcs ${dir}/${A_NAME}_model.c ${dir}/${A_NAME}_qp.c ${dir}/${A_NAME}_solver.c)
  add_custom_command(OUTPUT ${srcs} ${dir}/${A_NAME}_model.h ${dir}/${A_NAME}_qp.h ${dir}/${A_NAME}_solver.h ${dir}/${A_NAME}_config.h
    COMMAND nmpcgen generate ${A_SPEC} -o ${dir} -q
    DEPENDS nmpcgen ${A_SPEC}
    COMMENT "nmpcgen generate ${A_SPEC}" VERBATIM)
  add_library(${target} STATIC ${srcs})
  target_include_directories(${target} PUBLIC ${dir})
  set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  if(UNIX)
    string(TOUPPER ${A_NAME} upper)
    target_compile_definitions(${target} PRIVATE ${upper}_POSIX_CLOCK)
    target_link_libraries(${target} PUBLIC m)
  endif()
endfunction()
