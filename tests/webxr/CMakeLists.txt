# The WebXR page in headless Chromium with IWER (run.sh): the runtime in WebAssembly in the page
# (webxr_iwer, mode local), and the page sending to `avatarposer serve --web` (webxr_serve, mode
# serve). Both read the page from build-web/ (`make web`); when it is missing they fail and say so.
find_program(AP_NODE node)
if(NOT AP_NODE)
  set(AP_NODE node)
endif()
set(AP_WEB_DIR ${PROJECT_SOURCE_DIR}/build-web CACHE PATH "the built WebXR page (make web)")
set(modes local iwer)
if(AP_WITH_SERVE)
  list(APPEND modes serve serve)
endif()
if(TARGET avatarposer)
  while(modes)
    list(POP_FRONT modes mode name)
    add_test(NAME webxr_${name}
      COMMAND ${CMAKE_COMMAND} -E env NODE=${AP_NODE}
        bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh ${mode} $<TARGET_FILE_DIR:avatarposer> ${AP_WEB_DIR}
        ${CMAKE_CURRENT_BINARY_DIR}/out-${mode})
    # One at a time: each drives a Chromium that renders in software.
    set_tests_properties(webxr_${name} PROPERTIES TIMEOUT 300 LABELS webxr RUN_SERIAL ON)
  endwhile()
endif()
