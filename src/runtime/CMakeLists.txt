# ap_runtime: tracker features, network inference, IK, streaming, C API. Depends on ap_core only
# (no libzip, libpng or viewer). With ap_core it is libavatarposer (package/): compiled with
# hidden visibility, so the shared library exports the C API's AP_API functions only.
file(GLOB AP_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_runtime STATIC ${AP_RUNTIME_SOURCES})
ap_target_defaults(ap_runtime)
ap_library_visibility(ap_runtime)
target_link_libraries(ap_runtime PUBLIC ap_core)
# The trainer's config JSON in the weights' metadata (header-only; model_arch.h takes a json).
target_link_libraries(ap_runtime PUBLIC nlohmann_json::nlohmann_json)
