# The Python module's tests (docs/python.md): python3 -m unittest over the build tree's package
# (build/python), and the package from an installed prefix. ctest -R python runs them.
set(AP_PYTHON_TEST_ENV
  PYTHONPATH=${CMAKE_BINARY_DIR}/python
  AP_SOURCE_DIR=${PROJECT_SOURCE_DIR}
  AP_BIN_DIR=${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
  PYTHONDONTWRITEBYTECODE=1)
file(GLOB AP_PYTHON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(f ${AP_PYTHON_TESTS})
  get_filename_component(name ${f} NAME_WE)
  add_test(NAME python_${name}
    COMMAND ${Python3_EXECUTABLE} -m unittest -v ${name}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(python_${name} PROPERTIES ENVIRONMENT "${AP_PYTHON_TEST_ENV}" TIMEOUT 300)
endforeach()
add_test(NAME python_install
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR}
          ${Python3_EXECUTABLE})
set_tests_properties(python_install PROPERTIES TIMEOUT 300)
