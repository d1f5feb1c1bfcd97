# nmpcgen_add_solver(<target> SPEC <spec.json> [NAME <name>])
# Generates the C sources for <spec.json> at build time with the generator nmpcgen::nmpcgen and defines a
# static library <target> from them (C99, POSIX phase timers on), with the include folder attached.
# The generated name prefix is the spec's "name"; the compiled files are <name>_model.c, _qp.c, _solver.c
# (they include the algorithm sources nmpc_*.c of the same folder), in ${CMAKE_CURRENT_BINARY_DIR}/nmpcgen_<target>.
# A relative SPEC is taken from the current source folder. The sources are regenerated when the spec or
# the generator changes.
#
# NAME may be left out when the spec exists at configure time: "name" is then read from it, and editing
# the spec re-runs the configuration (a new name means new file names). NAME is needed for a spec that
# the build itself writes; when that spec already exists, it must carry the same name.
#
# One implementation for the build tree of nmpcgen (where nmpcgen::nmpcgen is an alias of the generator
# being built) and for an installed package (nmpcgenConfig.cmake, where it is the imported executable).
function(nmpcgen_add_solver target)
  cmake_parse_arguments(A "" "SPEC;NAME" "" ${ARGN})
  set(fn "nmpcgen_add_solver(${target})")
  if(A_UNPARSED_ARGUMENTS)
    message(FATAL_ERROR "${fn}: unknown arguments \"${A_UNPARSED_ARGUMENTS}\" (it takes SPEC and NAME)")
  endif()
  if(NOT A_SPEC)
    message(FATAL_ERROR "${fn}: SPEC <spec.json> is required")
  endif()
  if(NOT TARGET nmpcgen::nmpcgen)
    message(FATAL_ERROR "${fn}: no generator target nmpcgen::nmpcgen (use find_package(nmpcgen))")
  endif()
  get_property(languages GLOBAL PROPERTY ENABLED_LANGUAGES)
  if(NOT "C" IN_LIST languages)
    message(FATAL_ERROR "${fn}: the generated solver is C: enable the language C (project(<name> C) or enable_language(C))")
  endif()
  get_filename_component(spec "${A_SPEC}" ABSOLUTE BASE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")

  set(name "${A_NAME}")
  if(EXISTS "${spec}" AND NOT IS_DIRECTORY "${spec}")
    file(READ "${spec}" json)
    string(JSON spec_name ERROR_VARIABLE err GET "${json}" name)
    if(err)
      message(FATAL_ERROR "${fn}: SPEC ${spec} has no \"name\" (a string), or is not JSON: ${err}")
    endif()
    string(JSON mpc_type ERROR_VARIABLE err TYPE "${json}" mpc)
    if(err OR NOT mpc_type STREQUAL "OBJECT")
      message(FATAL_ERROR "${fn}: SPEC ${spec} has no \"mpc\" section: there is no solver to build from a model-only spec")
    endif()
    if(name AND NOT name STREQUAL spec_name)
      message(FATAL_ERROR "${fn}: NAME ${name} differs from the \"name\" of SPEC ${spec}, \"${spec_name}\"")
    endif()
    if(NOT name)
      set(name "${spec_name}")
      # the file names follow "name": re-read it when the spec changes
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${spec}")
    endif()
  elseif(NOT name)
    message(FATAL_ERROR "${fn}: SPEC ${spec} does not exist (give NAME <name> if the build writes it)")
  endif()
  if(NOT name MATCHES "^[A-Za-z_][A-Za-z0-9_]*$")
    message(FATAL_ERROR "${fn}: \"${name}\" is not a C identifier (the spec's \"name\" prefixes every symbol)")
  endif()

  set(dir ${CMAKE_CURRENT_BINARY_DIR}/nmpcgen_${target})
  set(srcs ${dir}/${name}_model.c ${dir}/${name}_qp.c ${dir}/${name}_solver.c)
  # The alias of the build tree is resolved so that DEPENDS orders the build after the generator's;
  # the file dependency makes a new generator (rebuilt or upgraded) regenerate.
  get_target_property(generator nmpcgen::nmpcgen ALIASED_TARGET)
  if(NOT generator)
    set(generator nmpcgen::nmpcgen)
  endif()
  add_custom_command(OUTPUT ${srcs} ${dir}/${name}_model.h ${dir}/${name}_qp.h ${dir}/${name}_solver.h ${dir}/${name}_config.h
    COMMAND $<TARGET_FILE:${generator}> generate ${spec} -o ${dir} -q
    DEPENDS ${generator} $<TARGET_FILE:${generator}> ${spec}
    COMMENT "nmpcgen generate ${spec}" VERBATIM)
  add_library(${target} STATIC ${srcs})
  target_include_directories(${target} PUBLIC ${dir})
  set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  if(UNIX)
    string(TOUPPER ${name} upper)
    target_compile_definitions(${target} PRIVATE ${upper}_POSIX_CLOCK)
    target_link_libraries(${target} PUBLIC m)
  endif()
endfunction()
