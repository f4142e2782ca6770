# tests/web: the WebAssembly runtime of `make web-runtime` (build-web/avatarposer.mjs and .wasm)
# in node against the native one. They fail, saying "run make web-runtime", when build-web/ has
# no module.
add_executable(test_web ${CMAKE_CURRENT_SOURCE_DIR}/test_wasm_parity.cc)
ap_target_defaults(test_web)
target_link_libraries(test_web PRIVATE ap_offline ap_runtime ap_core GTest::gtest_main)
target_compile_definitions(test_web PRIVATE AP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# CMU 01_01 through both engines, every push compared (test_wasm_parity.cc).
add_test(NAME web_wasm_parity COMMAND test_web --gtest_filter=WasmParity.*)
# The module's errors: bad weights, a wrong tracker count, bad options (wasm_errors.mjs).
add_test(NAME web_wasm_errors
  COMMAND node --no-experimental-fetch ${CMAKE_CURRENT_SOURCE_DIR}/wasm_errors.mjs
          ${PROJECT_SOURCE_DIR}/build-web ${PROJECT_SOURCE_DIR}/models/avatarposer.safetensors)
set_tests_properties(web_wasm_parity web_wasm_errors PROPERTIES TIMEOUT 300)

# make bench's native side of the WebAssembly comparison (scripts/bench.sh): the code bench.mjs
# times in the module (web/wasm/network_step.cc), built natively.
add_executable(web_network_step ${PROJECT_SOURCE_DIR}/web/wasm/network_step.cc
               ${PROJECT_SOURCE_DIR}/web/wasm/network_step_main.cc)
ap_target_defaults(web_network_step)
target_link_libraries(web_network_step PRIVATE ap_runtime ap_core)
