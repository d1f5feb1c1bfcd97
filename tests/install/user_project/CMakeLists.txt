# A user's project against an installed nmpcgen: find_package + nmpcgen_add_solver, NAME read from the
# spec. tests/install/package_checks.cmake configures it with -DCMAKE_PREFIX_PATH=<scratch root>/usr
# -DSPEC=<spec> (and -DSOLVER_NAME / -DUSER_LANGUAGES / -DNMPCGEN_WANTED for the refusals it checks).
cmake_minimum_required(VERSION 3.25)
set(USER_LANGUAGES C CACHE STRING "languages of the project (the refusal without C sets CXX)")
project(nmpcgen_user LANGUAGES ${USER_LANGUAGES})

set(NMPCGEN_WANTED 0.1 CACHE STRING "version asked of find_package (the refusal of another minor sets 0.2)")
find_package(nmpcgen ${NMPCGEN_WANTED} REQUIRED)
get_target_property(generator nmpcgen::nmpcgen LOCATION)
message(STATUS "nmpcgen generator: ${generator}")

set(SOLVER_NAME "" CACHE STRING "NAME passed to nmpcgen_add_solver (empty: none, read from the spec)")
if(SOLVER_NAME)
  nmpcgen_add_solver(controller SPEC ${SPEC} NAME ${SOLVER_NAME})
else()
  nmpcgen_add_solver(controller SPEC ${SPEC})
endif()
add_executable(user_app main.c)
target_link_libraries(user_app PRIVATE controller)
