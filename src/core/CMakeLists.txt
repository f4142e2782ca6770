# ap_core: rotations, skeleton, FK, file formats. Depends on Eigen, libzip, libpng only.
file(GLOB AP_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_core STATIC ${AP_CORE_SOURCES})
ap_target_defaults(ap_core)
target_link_libraries(ap_core PUBLIC Eigen3::Eigen PRIVATE PkgConfig::LIBZIP PNG::PNG Threads::Threads
  nlohmann_json::nlohmann_json)
