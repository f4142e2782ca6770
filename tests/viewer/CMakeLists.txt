# The viewer page in headless Chromium (run.sh): registered only where /usr/bin/chromium and
# node exist (scripts/install-deps.sh installs both) and the avatarposer tool is built.
find_program(AP_NODE node)
if(EXISTS /usr/bin/chromium AND AP_NODE AND TARGET avatarposer)
  add_test(NAME viewer_chromium
    COMMAND ${CMAKE_COMMAND} -E env NODE=${AP_NODE}
      bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh $<TARGET_FILE_DIR:avatarposer>
      ${CMAKE_CURRENT_BINARY_DIR}/out)
  set_tests_properties(viewer_chromium PROPERTIES TIMEOUT 150 LABELS viewer)
endif()
