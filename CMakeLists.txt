# AvatarPoser in C++: full body from a headset and two controllers.
# Layout: src/core (math, skeleton/FK, SMPL-22, safetensors, errors), src/io (file formats),
# src/viz (pictures, the viewer page), src/runtime (inference, IK, C API; with core it is the
# installable libavatarposer, package/), src/offline (data preparation, training, evaluation;
# the only place libtorch may appear), src/serve (live I/O, liblo).
cmake_minimum_required(VERSION 3.20)
project(avatarposer VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(AP_SANITIZE "Build core and runtime tests with AddressSanitizer and UBSan only" OFF)
option(AP_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(AP_WITH_TORCH "Build the libtorch trainer (offline/train)" ON)
option(AP_WITH_SERVE "Build avatarposer serve (src/serve: liblo, libwebsockets, OpenSSL)" ON)
option(AP_WITH_PYTHON "Build the Python module (bindings/python: pybind11)" ON)
option(AP_BENCH "Build benchmarks" ON)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(PNG REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# Warnings are errors in our own code.
set(AP_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # Eigen 3.4 trips GCC 12's -Wmaybe-uninitialized / -Warray-bounds in optimised builds.
  list(APPEND AP_WARNINGS -Wno-maybe-uninitialized -Wno-array-bounds -Wno-stringop-overflow)
endif()
set(AP_SAN_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)

function(ap_target_defaults tgt)
  target_compile_options(${tgt} PRIVATE ${AP_WARNINGS})
  target_include_directories(${tgt} PUBLIC ${PROJECT_SOURCE_DIR}/src ${PROJECT_SOURCE_DIR}/include)
  if(AP_FUZZ)
    # Coverage for libFuzzer in the code under test, not only in the harnesses.
    target_compile_options(${tgt} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
  if(AP_SANITIZE OR AP_FUZZ)
    target_compile_options(${tgt} PRIVATE ${AP_SAN_FLAGS})
    target_link_options(${tgt} PUBLIC -fsanitize=address,undefined)
  endif()
endfunction()

# The libraries that go into libavatarposer (ap_core, ap_runtime) are compiled with hidden
# visibility: the shared library exports the C API's AP_API functions only.
function(ap_library_visibility tgt)
  set_target_properties(${tgt} PROPERTIES C_VISIBILITY_PRESET hidden CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  target_compile_definitions(${tgt} PRIVATE AP_BUILDING_LIBRARY)
endfunction()

add_subdirectory(src/core)
add_subdirectory(src/io)
add_subdirectory(src/viz)
add_subdirectory(src/runtime)
if(NOT AP_SANITIZE)
  # The fuzz build has the offline and serve libraries too (their parsers are fuzzed).
  add_subdirectory(src/offline)
  add_subdirectory(src/serve)
endif()
if(NOT AP_SANITIZE AND NOT AP_FUZZ)
  add_subdirectory(tools)
  # libavatarposer (shared and static), its install rules, CMake package and pkg-config files.
  add_subdirectory(package)
  # import avatarposer: the pybind11 module (docs/python.md).
  add_subdirectory(bindings/python)
endif()

if(AP_FUZZ)
  add_subdirectory(fuzz)
else()
  enable_testing()
  add_subdirectory(tests)
  if(AP_BENCH AND NOT AP_SANITIZE)
    add_subdirectory(bench)
  endif()
endif()
