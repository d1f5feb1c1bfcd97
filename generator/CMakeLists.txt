# The generator: parse -> validate -> model IR -> emit (nmpcgen_generation), the reference solvers
# (nmpcgen_reference) and the CLI (nmpcgen).
file(GLOB NMPCGEN_TEMPLATES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/templates/*.mustache)
file(GLOB NMPCGEN_ALGORITHM_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/solver/*.c ${PROJECT_SOURCE_DIR}/solver/*.h)
file(GLOB NMPCGEN_BINDING_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bindings/nmpc_*)
set(EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/templates_embedded.cpp)
string(REPLACE ";" "|" NMPCGEN_TEMPLATE_ARG "${NMPCGEN_TEMPLATES}")  # ";" would split the command
string(REPLACE ";" "|" NMPCGEN_SOURCE_ARG "${NMPCGEN_ALGORITHM_SOURCES}")
string(REPLACE ";" "|" NMPCGEN_BINDING_ARG "${NMPCGEN_BINDING_SOURCES}")
add_custom_command(
  OUTPUT ${EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EMBEDDED} "-DFILES=${NMPCGEN_TEMPLATE_ARG}" "-DSOURCES=${NMPCGEN_SOURCE_ARG}" "-DBINDINGS=${NMPCGEN_BINDING_ARG}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_templates.cmake
  DEPENDS ${NMPCGEN_TEMPLATES} ${NMPCGEN_ALGORITHM_SOURCES} ${NMPCGEN_BINDING_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_templates.cmake
  COMMENT "Embedding templates/*.mustache, solver/* and bindings/* into the generator"
  VERBATIM)

# Generation: spec -> validated spec -> IRs -> C sources. The dense reference model is part of it:
# loading a spec checks its test vectors against that model (Eigen's dense, header-only part).
add_library(nmpcgen_generation STATIC
  spec_parse.cpp
  spec_validate.cpp
  model_ir.cpp
  c_format.cpp
  emit_model.cpp
  pipeline.cpp
  output_folder.cpp
  ocp_ir.cpp
  emit_solver.cpp
  reference_model.cpp
  ${EMBEDDED})
target_include_directories(nmpcgen_generation PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(nmpcgen_generation PUBLIC nlohmann_json::nlohmann_json Eigen3::Eigen)
target_compile_options(nmpcgen_generation PRIVATE -Wall -Wextra)

# Reference: the reference QP solver and the reference NMPC, used by `nmpcgen verify` and the tests.
# Only this library needs Eigen's sparse solvers and SuiteSparse UMFPACK (the KKT factorisation).
add_library(nmpcgen_reference STATIC
  reference_qp.cpp
  reference_solver.cpp)
target_link_libraries(nmpcgen_reference PUBLIC nmpcgen_generation)
target_compile_options(nmpcgen_reference PRIVATE -Wall -Wextra)
find_path(UMFPACK_INCLUDE_DIR umfpack.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(UMFPACK_LIB umfpack REQUIRED)
find_library(AMD_LIB amd REQUIRED)
find_library(SUITESPARSECONFIG_LIB suitesparseconfig REQUIRED)
target_include_directories(nmpcgen_reference PRIVATE ${UMFPACK_INCLUDE_DIR})
target_link_libraries(nmpcgen_reference PRIVATE ${UMFPACK_LIB} ${AMD_LIB} ${SUITESPARSECONFIG_LIB})

add_executable(nmpcgen main.cpp verify.cpp)
target_link_libraries(nmpcgen PRIVATE nmpcgen_generation nmpcgen_reference CLI11::CLI11)
target_compile_options(nmpcgen PRIVATE -Wall -Wextra)
# the name nmpcgen_add_solver() uses, as in an installed package (find_package(nmpcgen))
add_executable(nmpcgen::nmpcgen ALIAS nmpcgen)
