# serve's tests: test_serve (gtest: coordinates, input parsing, VRChat/VMC messages, a liblo
# loopback round trip, the web bridge with an OpenSSL client) and serve_e2e, serve_web_e2e
# (avatarposer serve with oscsend/oscdump, and --web with a python3 WebSocket client; bounded in
# time).
file(GLOB AP_SERVE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(test_serve ${AP_SERVE_TEST_SOURCES})
ap_target_defaults(test_serve)
target_link_libraries(test_serve PRIVATE ap_serve ap_runtime ap_core PkgConfig::LIBLO
  PkgConfig::OPENSSL nlohmann_json::nlohmann_json Threads::Threads GTest::gtest_main)
target_compile_definitions(test_serve PRIVATE AP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Named serve.Suite.Test, so that ctest -R serve runs every serve test.
gtest_discover_tests(test_serve TEST_PREFIX serve. DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)

find_program(AP_OSCSEND oscsend)
find_program(AP_OSCDUMP oscdump)
find_program(AP_PYTHON3 python3)
if(AP_OSCSEND AND AP_OSCDUMP AND AP_PYTHON3)
  add_test(NAME serve_e2e
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/serve_e2e.sh $<TARGET_FILE:avatarposer>
            ${PROJECT_SOURCE_DIR})
  set_tests_properties(serve_e2e PROPERTIES TIMEOUT 60 SKIP_RETURN_CODE 77)
else()
  message(STATUS "oscsend/oscdump/python3 missing (apt-get install liblo-tools): serve_e2e skipped")
endif()
if(AP_OSCDUMP AND AP_PYTHON3)
  add_test(NAME serve_web_e2e
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/serve_web_e2e.sh $<TARGET_FILE:avatarposer>
            ${PROJECT_SOURCE_DIR})
  set_tests_properties(serve_web_e2e PROPERTIES TIMEOUT 60 SKIP_RETURN_CODE 77)
else()
  message(STATUS "oscdump/python3 missing (apt-get install liblo-tools): serve_web_e2e skipped")
endif()
