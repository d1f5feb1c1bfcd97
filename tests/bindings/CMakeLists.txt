# The bindings of the generated solver (docs/bindings.md): Python (pybind11) and the Octave/MATLAB MEX
# function, each built through a folder generated with --python / --mex and compared with a C closed loop
# bit for bit. Added from the top level after examples/hcci, whose closed loop and plant module they use.
# A missing tool skips a test (exit 77) only outside CI.

set(BINDINGS_WORK ${CMAKE_CURRENT_BINARY_DIR})
if(TARGET hcci_plant_python)
  set(plant_dir $<TARGET_FILE_DIR:hcci_plant_python>)
else()
  set(plant_dir "")
endif()
add_test(NAME python_binding_closed_loop
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/python_binding_test.sh $<TARGET_FILE:nmpcgen> ${PROJECT_SOURCE_DIR}
          ${BINDINGS_WORK}/python "${plant_dir}" $<TARGET_FILE:hcci_closed_loop> ${CMAKE_C_COMPILER} ${CMAKE_CXX_COMPILER})
set_tests_properties(python_binding_closed_loop PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300 PASS_REGULAR_EXPRESSION "PASS")

add_test(NAME octave_mex_closed_loop
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/octave_mex_test.sh $<TARGET_FILE:nmpcgen> ${PROJECT_SOURCE_DIR} ${BINDINGS_WORK}/octave 200)
set_tests_properties(octave_mex_closed_loop PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300 PASS_REGULAR_EXPRESSION "PASS")

# --python / --mex need the solver: a spec without an mpc section is refused, nothing written
add_test(NAME generate_bindings_need_mpc
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/bindings_need_mpc.sh $<TARGET_FILE:nmpcgen> ${PROJECT_SOURCE_DIR} ${BINDINGS_WORK}/no_mpc)
set_tests_properties(generate_bindings_need_mpc PROPERTIES PASS_REGULAR_EXPRESSION "PASS")

# The example script (examples/hcci/python_closed_loop.py) with the module the test above built: 200
# cycles on the plant, the figure written, settled IMEP RMSE below 0.2 bar (0.056 measured)
set_tests_properties(python_binding_closed_loop PROPERTIES FIXTURES_SETUP python_module)
if(TARGET hcci_plant_python)
  add_test(NAME python_example_closed_loop
    COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/examples/hcci/python_closed_loop.py --build ${PROJECT_BINARY_DIR}
            --out ${BINDINGS_WORK}/example --module-dir ${BINDINGS_WORK}/python/build)
  set_tests_properties(python_example_closed_loop PROPERTIES FIXTURES_REQUIRED python_module TIMEOUT 120
                       PASS_REGULAR_EXPRESSION "settled IMEP RMSE 0\\.[01][0-9][0-9] bar")
endif()
