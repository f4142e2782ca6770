# The Python module `avatarposer` (docs/python.md): the pybind11 extension _avatarposer over the
# pose engine, the motion readers and writers and the metrics, with the package's own Python
# files beside it. Built into ${CMAKE_BINARY_DIR}/python/avatarposer (PYTHONPATH=build/python)
# and installed as a whole to PREFIX/lib/python3/dist-packages/avatarposer. Part of the product:
# a build without it is asked for (-DAP_WITH_PYTHON=OFF), never silent.
if(NOT AP_WITH_PYTHON)
  return()
endif()
# Debian's Python (/usr/bin/python3, where python3-pybind11 and python3-numpy live) unless
# -DPython3_EXECUTABLE names another.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python the module is built for")
endif()
set(AP_PYTHON_HINT "run scripts/install-deps.sh (it installs python3-dev, python3-pybind11 and \
python3-numpy), or configure with -DAP_WITH_PYTHON=OFF for a build without the Python module")
find_package(Python3 3.9 COMPONENTS Interpreter Development.Module)
if(NOT Python3_FOUND)
  message(FATAL_ERROR "avatarposer: Python 3 with its headers not found: ${AP_PYTHON_HINT}")
endif()
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import pybind11; print(pybind11.get_cmake_dir())"
  OUTPUT_VARIABLE AP_PYBIND11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE AP_PYBIND11_RC
  ERROR_QUIET)
if(AP_PYBIND11_RC EQUAL 0)
  find_package(pybind11 2.10 CONFIG QUIET HINTS ${AP_PYBIND11_DIR})
endif()
if(NOT pybind11_FOUND)
  message(FATAL_ERROR "avatarposer: pybind11 for ${Python3_EXECUTABLE} not found: ${AP_PYTHON_HINT}")
endif()
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import numpy" RESULT_VARIABLE AP_NUMPY_RC
  OUTPUT_QUIET ERROR_QUIET)
if(NOT AP_NUMPY_RC EQUAL 0)
  message(FATAL_ERROR "avatarposer: numpy for ${Python3_EXECUTABLE} not found: ${AP_PYTHON_HINT}")
endif()
message(STATUS "avatarposer: the Python module for ${Python3_EXECUTABLE} "
               "(Python ${Python3_VERSION}, pybind11 ${pybind11_VERSION})")

set(AP_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/avatarposer)
# NO_EXTRAS: no link-time optimisation of this one file (the engine is in the static libraries).
pybind11_add_module(avatarposer_python MODULE NO_EXTRAS module.cc)
ap_target_defaults(avatarposer_python)
target_link_libraries(avatarposer_python PRIVATE ap_offline ap_io ap_runtime ap_core
  nlohmann_json::nlohmann_json)
target_compile_definitions(avatarposer_python PRIVATE
  AP_DEFAULT_MODEL="${PROJECT_SOURCE_DIR}/models/avatarposer.safetensors")
set_target_properties(avatarposer_python PROPERTIES OUTPUT_NAME _avatarposer
  LIBRARY_OUTPUT_DIRECTORY ${AP_PYTHON_PACKAGE_DIR})

# The package's Python files (whatever lies in avatarposer/: __init__.py, the stub, the torch
# model and ONNX export) copied beside the extension.
file(GLOB AP_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/avatarposer/*.py
  ${CMAKE_CURRENT_SOURCE_DIR}/avatarposer/*.pyi ${CMAKE_CURRENT_SOURCE_DIR}/avatarposer/py.typed)
set(AP_PYTHON_COPIES)
foreach(f ${AP_PYTHON_FILES})
  get_filename_component(name ${f} NAME)
  add_custom_command(OUTPUT ${AP_PYTHON_PACKAGE_DIR}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${f} ${AP_PYTHON_PACKAGE_DIR}/${name}
    DEPENDS ${f} COMMENT "avatarposer/${name} into build/python")
  list(APPEND AP_PYTHON_COPIES ${AP_PYTHON_PACKAGE_DIR}/${name})
endforeach()
add_custom_target(avatarposer_python_files ALL DEPENDS ${AP_PYTHON_COPIES})
add_dependencies(avatarposer_python avatarposer_python_files)

# Debian's layout for /usr/bin/python3 (also under any other prefix).
install(TARGETS avatarposer_python LIBRARY DESTINATION lib/python3/dist-packages/avatarposer)
install(FILES ${AP_PYTHON_FILES} DESTINATION lib/python3/dist-packages/avatarposer)
