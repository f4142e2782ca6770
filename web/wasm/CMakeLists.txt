# The runtime in WebAssembly (make web-runtime): src/core and src/runtime, compiled by
# emscripten's em++ into build-web/avatarposer.wasm and the ES module build-web/avatarposer.mjs
# (emscripten's loader, then web/wasm/avatarposer_api.js: createEngine and the rest, see there).
# Configure with emcmake (see the Makefile): emscripten's sysroot must not search /usr/include
# (glibc's headers break it), so the header-only libraries come in through a folder holding only
# links to them.
cmake_minimum_required(VERSION 3.20)
project(avatarposer_web LANGUAGES CXX)

if(NOT EMSCRIPTEN)
  message(FATAL_ERROR "web/wasm builds with emscripten: emcmake cmake -S web/wasm -B build-web")
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
get_filename_component(AP_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)

set(AP_THIRD_PARTY ${CMAKE_BINARY_DIR}/third_party)
foreach(dep nlohmann fast_float eigen3/Eigen)
  get_filename_component(name ${dep} NAME)
  if(NOT EXISTS /usr/include/${dep})
    message(FATAL_ERROR "/usr/include/${dep} is missing: scripts/install-deps.sh installs it")
  endif()
  file(MAKE_DIRECTORY ${AP_THIRD_PARTY})
  file(CREATE_LINK /usr/include/${dep} ${AP_THIRD_PARTY}/${name} SYMBOLIC)
endforeach()

file(GLOB AP_WEB_SOURCES CONFIGURE_DEPENDS ${AP_ROOT}/src/core/*.cc ${AP_ROOT}/src/runtime/*.cc)
list(APPEND AP_WEB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/web_api.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/network_step.cc)
add_executable(avatarposer ${AP_WEB_SOURCES})
set_target_properties(avatarposer PROPERTIES SUFFIX ".mjs")
target_include_directories(avatarposer PRIVATE ${AP_ROOT}/src ${AP_ROOT}/include)
target_include_directories(avatarposer SYSTEM PRIVATE ${AP_THIRD_PARTY})
set(AP_WEB_FLAGS -O2 -msimd128 -fexceptions)
# The native build's warnings, but for wasm32's 64-to-32-bit narrowings (std::streamoff to
# std::streamsize and the like: the same size natively).
target_compile_options(avatarposer PRIVATE ${AP_WEB_FLAGS} -Wall -Wextra -Wpedantic -Wshadow
                       -Wconversion -Wno-sign-conversion -Wno-shorten-64-to-32 -Werror)
set(AP_API_JS ${CMAKE_CURRENT_SOURCE_DIR}/avatarposer_api.js)
set(AP_EXPORTS
    _malloc _free _ap_options_default _ap_engine_create _ap_engine_destroy _ap_engine_num_trackers
    _ap_engine_push _ap_engine_get_pose _ap_engine_reset _ap_engine_last_error
    _ap_engine_set_calibration _ap_engine_get_calibration _ap_engine_begin_tpose
    _ap_engine_tpose_state _ap_calibration_default _ap_calibration_xr_devices
    _ap_calibration_xr_hands _ap_calibration_set_stature _ap_convert_trackers _ap_convert_pose
    _ap_joint_name _ap_joint_parent _ap_web_layout _ap_web_time_network_step)
list(JOIN AP_EXPORTS "," AP_EXPORTS_LIST)
target_link_options(avatarposer PRIVATE ${AP_WEB_FLAGS} -sMODULARIZE -sEXPORT_ES6
  -sEXPORT_NAME=createAvatarposerModule -sENVIRONMENT=web -sALLOW_MEMORY_GROWTH
  -sFORCE_FILESYSTEM -sEXPORTED_FUNCTIONS=${AP_EXPORTS_LIST}
  -sEXPORTED_RUNTIME_METHODS=FS,UTF8ToString,stringToUTF8,lengthBytesUTF8
  --extern-post-js ${AP_API_JS})
set_property(TARGET avatarposer APPEND PROPERTY LINK_DEPENDS ${AP_API_JS})
# bench.mjs beside the module it imports.
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/bench.mjs ${CMAKE_BINARY_DIR}/bench.mjs COPYONLY)
