# ap_runtime: tracker features, network inference, IK, streaming, C API. Depends on ap_core only.
file(GLOB AP_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_runtime STATIC ${AP_RUNTIME_SOURCES})
ap_target_defaults(ap_runtime)
target_link_libraries(ap_runtime PUBLIC ap_core)
# network.cc reads the trainer's config JSON from the weights' metadata (header-only).
target_link_libraries(ap_runtime PRIVATE nlohmann_json::nlohmann_json)
