# The WebXR page in headless Chromium with IWER (run.sh): the runtime in WebAssembly in the page
# (webxr_iwer), and the page sending to `avatarposer serve --web` (webxr_serve). Both read the
# page from build-web/ (`make web`); when it is missing they fail and say so.
find_program(AP_NODE node)
if(NOT AP_NODE)
  set(AP_NODE node)
endif()
set(AP_WEB_DIR ${PROJECT_SOURCE_DIR}/build-web CACHE PATH "the built WebXR page (make web)")
if(TARGET avatarposer)
  add_test(NAME webxr_iwer
    COMMAND ${CMAKE_COMMAND} -E env NODE=${AP_NODE}
      bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh local $<TARGET_FILE_DIR:avatarposer> ${AP_WEB_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/out)
  set_tests_properties(webxr_iwer PROPERTIES TIMEOUT 180 LABELS webxr)
endif()
if(TARGET avatarposer AND AP_WITH_SERVE)
  add_test(NAME webxr_serve
    COMMAND ${CMAKE_COMMAND} -E env NODE=${AP_NODE}
      bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh serve $<TARGET_FILE_DIR:avatarposer> ${AP_WEB_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/out)
  set_tests_properties(webxr_serve PROPERTIES TIMEOUT 180 LABELS webxr)
endif()
