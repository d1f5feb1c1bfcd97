# Installation (cmake --install), the CMake package config (find_package(nmpcgen)) and the Debian package
# (cpack -G DEB). The generator embeds the templates and the algorithm sources at build time
# (generator/embed_templates.cmake), so it needs no file of the install tree at run time: solver/ is
# installed for reading and for builds that use the algorithm sources directly, the templates are not.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(NMPCGEN_INSTALL_DATADIR ${CMAKE_INSTALL_DATADIR}/nmpcgen)
set(NMPCGEN_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/nmpcgen)

install(TARGETS nmpcgen EXPORT nmpcgenTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
file(GLOB importers CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/generator/importers/*.py)
install(PROGRAMS ${importers} DESTINATION ${NMPCGEN_INSTALL_DATADIR}/importers)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/solver/ DESTINATION ${NMPCGEN_INSTALL_DATADIR}/solver)
install(FILES ${PROJECT_SOURCE_DIR}/specs/hcci.json ${PROJECT_SOURCE_DIR}/specs/nmpcgen-spec.schema.json
        DESTINATION ${NMPCGEN_INSTALL_DATADIR}/specs)
# README.md links docs/...: the same layout keeps the links working
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/CHANGELOG.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs)

install(EXPORT nmpcgenTargets NAMESPACE nmpcgen:: DESTINATION ${NMPCGEN_INSTALL_CMAKEDIR})
configure_package_config_file(nmpcgenConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/nmpcgenConfig.cmake
  INSTALL_DESTINATION ${NMPCGEN_INSTALL_CMAKEDIR} PATH_VARS NMPCGEN_INSTALL_DATADIR)
# The generator's word size says nothing about the code it writes (a 64-bit host generates for 32-bit
# targets), hence ARCH_INDEPENDENT; before 1.0 a minor version may change the spec or the generated API.
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/nmpcgenConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/nmpcgenConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/nmpcgenConfigVersion.cmake
              ${PROJECT_SOURCE_DIR}/generator/nmpcgen_solver.cmake
        DESTINATION ${NMPCGEN_INSTALL_CMAKEDIR})

# Debian package. Depends comes from dpkg-shlibdeps (dpkg-dev) on the binary: UMFPACK and its SuiteSparse
# and BLAS/LAPACK libraries (the reference solver of `nmpcgen verify`), libstdc++, libc. Recommends: what
# uses the output (a C compiler: `verify` and every generated folder; CMake: nmpcgen_add_solver) and the
# ONNX importer's Python modules; Suggests: PyTorch (large) for the torch importer.
set(NMPCGEN_PACKAGE_CONTACT "nmpcgen maintainers <maintainers@nmpcgen.invalid>" CACHE STRING
    "Maintainer field of the Debian package")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME nmpcgen)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "${NMPCGEN_PACKAGE_CONTACT}")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "generator of allocation-free C99 nonlinear MPC for recurrent networks")
set(CPACK_PACKAGE_DESCRIPTION "nmpcgen turns a JSON spec of a small recurrent network (dense layers around an LSTM) \
into self-contained, allocation-free C99 nonlinear model predictive control: the model, its Jacobians, \
a Gauss-Newton SQP/RTI and QP solvers. Includes the ONNX and PyTorch importers and a CMake package \
(find_package(nmpcgen), nmpcgen_add_solver).")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION devel)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "gcc | c-compiler, cmake (>= 3.25), python3, python3-numpy, python3-onnx")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "python3-torch")
include(CPack)
