# tests/onnx: the ONNX export (`avatarposer onnx`, docs/onnx.md) and the PyTorch model behind it
# (bindings/python/avatarposer/torch_model.py), against our engine on CMU 01_01: onnxruntime
# (npm onnxruntime-node, tools/onnxruntime) runs the exported graphs, PyTorch the model. They
# need python3 with torch and onnx (python3-torch, python3-onnx) and node with
# tools/onnxruntime/node_modules (scripts/install-deps.sh); when one is missing they fail and
# say so.
add_executable(onnx_reference ${CMAKE_CURRENT_SOURCE_DIR}/onnx_reference.cc)
ap_target_defaults(onnx_reference)
target_link_libraries(onnx_reference PRIVATE ap_offline ap_runtime ap_core
  nlohmann_json::nlohmann_json)

# The interpreter the tests run: the first with torch and onnx (Debian's is /usr/bin/python3).
set(AP_ONNX_PYTHON "")
foreach(py python3 /usr/bin/python3)
  execute_process(COMMAND ${py} -c "import torch, onnx" RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(rc EQUAL 0)
    set(AP_ONNX_PYTHON ${py})
    break()
  endif()
endforeach()
find_program(AP_ONNX_NODE node)

set(model ${PROJECT_SOURCE_DIR}/models/avatarposer.safetensors)
set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
set(ort ${PROJECT_SOURCE_DIR}/tools/onnxruntime/node_modules)
if(NOT AP_ONNX_PYTHON OR NOT AP_ONNX_NODE OR NOT TARGET avatarposer_python)
  add_test(NAME onnx_requirements COMMAND bash -c
    "echo 'tests/onnx need python3 with torch and onnx, node and the Python module (AP_WITH_PYTHON): run scripts/install-deps.sh, then re-configure' >&2; exit 1")
  return()
endif()

# Our engine's windows and outputs (onnx_reference.cc), then both exports of the shipped model.
add_test(NAME onnx_reference
  COMMAND bash -c "mkdir -p ${out} && $<TARGET_FILE:onnx_reference> dump ${model} ${out}")
set(env AVATARPOSER_PYTHON=${AP_ONNX_PYTHON})
add_test(NAME onnx_export_full COMMAND ${CMAKE_COMMAND} -E env ${env}
  bash -c "mkdir -p ${out} && $<TARGET_FILE:avatarposer> onnx ${model} ${out}/full.onnx")
add_test(NAME onnx_export_streaming COMMAND ${CMAKE_COMMAND} -E env ${env}
  bash -c "mkdir -p ${out} && $<TARGET_FILE:avatarposer> onnx ${model} ${out}/step.onnx --streaming")
set_tests_properties(onnx_reference PROPERTIES FIXTURES_SETUP onnx_ref)
add_test(NAME onnx_export_full_opset15 COMMAND ${CMAKE_COMMAND} -E env ${env}
  bash -c "mkdir -p ${out} && $<TARGET_FILE:avatarposer> onnx ${model} ${out}/full15.onnx --opset 15")
set_tests_properties(onnx_export_full onnx_export_streaming onnx_export_full_opset15 PROPERTIES
  FIXTURES_SETUP onnx_files)

# onnxruntime on the exported graphs against the engine, within 1e-4 (ort.mjs).
add_test(NAME onnx_ort_full COMMAND ${AP_ONNX_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/ort.mjs parity
  ${ort} ${out}/full.onnx ${out})
add_test(NAME onnx_ort_streaming COMMAND ${AP_ONNX_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/ort.mjs parity
  ${ort} ${out}/step.onnx ${out})
add_test(NAME onnx_ort_full_opset15 COMMAND ${AP_ONNX_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/ort.mjs
  parity ${ort} ${out}/full15.onnx ${out})
set_tests_properties(onnx_ort_full onnx_ort_streaming onnx_ort_full_opset15 PROPERTIES
  FIXTURES_REQUIRED "onnx_ref;onnx_files" TIMEOUT 120)

# The PyTorch model: the engine's outputs, a training step, weights written back and run by the
# engine (test_torch_model.py); the command's errors (test_errors.sh).
add_test(NAME onnx_torch_model COMMAND ${CMAKE_COMMAND} -E env
  PYTHONPATH=${CMAKE_BINARY_DIR}/python AP_ONNX_OUT=${out} AP_MODEL=${model}
  AP_ONNX_REFERENCE=$<TARGET_FILE:onnx_reference>
  ${AP_ONNX_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_torch_model.py -v)
set_tests_properties(onnx_torch_model PROPERTIES FIXTURES_REQUIRED onnx_ref TIMEOUT 300)
add_test(NAME onnx_errors COMMAND ${CMAKE_COMMAND} -E env ${env}
  bash ${CMAKE_CURRENT_SOURCE_DIR}/test_errors.sh $<TARGET_FILE:avatarposer> ${model}
  ${CMAKE_CURRENT_BINARY_DIR}/errors)
set_tests_properties(onnx_errors PROPERTIES TIMEOUT 120)
