# ap_serve: `avatarposer serve`'s live I/O: JSON-lines and OSC input, VRChat OSC and VMC output
# (liblo), the web bridge (--web: the WebXR page over HTTPS and its WebSocket; libwebsockets with
# OpenSSL, which also makes the self-signed certificate). Kept out of ap_runtime so the runtime
# core never depends on them. Part of the product: a build without it is asked for
# (-DAP_WITH_SERVE=OFF), never silent.
if(NOT AP_WITH_SERVE)
  return()
endif()
pkg_check_modules(LIBLO IMPORTED_TARGET GLOBAL liblo)
if(NOT LIBLO_FOUND)
  message(FATAL_ERROR "avatarposer: liblo not found: run scripts/install-deps.sh (it installs "
                      "liblo-dev), or configure with -DAP_WITH_SERVE=OFF for a build without "
                      "avatarposer serve")
endif()
pkg_check_modules(LIBWEBSOCKETS IMPORTED_TARGET GLOBAL libwebsockets)
pkg_check_modules(OPENSSL IMPORTED_TARGET GLOBAL openssl)
if(NOT LIBWEBSOCKETS_FOUND OR NOT OPENSSL_FOUND)
  message(FATAL_ERROR "avatarposer: libwebsockets or OpenSSL not found (serve --web): run "
                      "scripts/install-deps.sh (it installs libwebsockets-dev and libssl-dev), "
                      "or configure with -DAP_WITH_SERVE=OFF for a build without avatarposer serve")
endif()
file(GLOB AP_SERVE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_serve STATIC ${AP_SERVE_SOURCES})
ap_target_defaults(ap_serve)
target_link_libraries(ap_serve PUBLIC ap_runtime ap_core PRIVATE PkgConfig::LIBLO
  PkgConfig::LIBWEBSOCKETS PkgConfig::OPENSSL nlohmann_json::nlohmann_json Threads::Threads)
# Tells tools/avatarposer/cmd_serve.cc that the serve library is there.
target_compile_definitions(ap_serve PUBLIC AP_HAVE_SERVE=1)
