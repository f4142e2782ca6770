# Tests: tests/core and tests/runtime run in every build (also under ASan/UBSan);
# tests/offline, tests/tools and tests/install only in the normal build.
find_package(GTest REQUIRED)
include(GoogleTest)

# ap_add_test_dir(dir libs...): one gtest binary per directory, every *.cc in it.
function(ap_add_test_dir dir)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.cc)
  if(NOT srcs)
    return()
  endif()
  set(tgt test_${dir})
  add_executable(${tgt} ${srcs})
  ap_target_defaults(${tgt})
  target_link_libraries(${tgt} PRIVATE ${ARGN} GTest::gtest_main)
  target_compile_definitions(${tgt} PRIVATE
    AP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    AP_DATA_DIR="${PROJECT_SOURCE_DIR}/data/mocap"
    AP_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  gtest_discover_tests(${tgt} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

# test_core covers the core and the formats and pictures split from it (src/io, src/viz).
ap_add_test_dir(core ap_viz ap_io ap_core)
ap_add_test_dir(runtime ap_runtime ap_core)
if(NOT AP_SANITIZE)
  ap_add_test_dir(offline ap_offline ap_runtime ap_core)
  if(TARGET ap_train)
    ap_add_test_dir(train ap_train ap_offline ap_runtime ap_core)
  endif()
  ap_add_test_dir(tools ap_viz ap_io ap_runtime ap_core)
  # The installed libavatarposer from a user's side (package/): cmake --install into a temporary
  # prefix, examples/c with the README's pkg-config lines, examples/cmake with find_package.
  add_test(NAME install_consumers
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/install_test.sh ${CMAKE_BINARY_DIR}
            ${PROJECT_SOURCE_DIR} ${CMAKE_INSTALL_LIBDIR} ${CMAKE_GENERATOR})
  set_tests_properties(install_consumers PROPERTIES TIMEOUT 120)
  add_subdirectory(viewer)
  add_subdirectory(webxr)
  add_subdirectory(web)
  # The ONNX export and the PyTorch model (python3-torch): left out with the trainer (NO_TORCH=1).
  if(AP_WITH_TORCH)
    add_subdirectory(onnx)
  endif()
  if(TARGET ap_serve)
    add_subdirectory(serve)
  endif()
  if(TARGET avatarposer_python)
    add_subdirectory(python)
  endif()
  # The C# bindings (bindings/csharp) and the Unity package (bindings/unity) under Mono.
  add_subdirectory(csharp)
endif()
