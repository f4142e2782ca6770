# ap_core: the small core every part links: rotations, skeletons and FK, SMPL-22, motions,
# safetensors, atomic file writes, errors. Depends on Eigen only (nlohmann-json, header-only,
# reads the safetensors header inside safetensors.cc). Compiled with hidden visibility: it goes
# into libavatarposer.so, which exports the C API only (package/).
file(GLOB AP_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_core STATIC ${AP_CORE_SOURCES})
ap_target_defaults(ap_core)
ap_library_visibility(ap_core)
target_link_libraries(ap_core PUBLIC Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
