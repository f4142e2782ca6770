# The viewer page in headless Chromium (run.sh), wherever the avatarposer tool is built: without
# chromium or node (scripts/install-deps.sh installs both) the test fails and says so.
find_program(AP_NODE node)
if(NOT AP_NODE)
  set(AP_NODE node)
endif()
if(TARGET avatarposer)
  add_test(NAME viewer_chromium
    COMMAND ${CMAKE_COMMAND} -E env NODE=${AP_NODE}
      bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh $<TARGET_FILE_DIR:avatarposer>
      ${CMAKE_CURRENT_BINARY_DIR}/out)
  set_tests_properties(viewer_chromium PROPERTIES TIMEOUT 150 LABELS viewer)
endif()
