# ap_core: rotations, skeleton, FK, file formats. Depends on Eigen, libzip, libpng only.
file(GLOB AP_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_core STATIC ${AP_CORE_SOURCES})
ap_target_defaults(ap_core)
target_link_libraries(ap_core PUBLIC Eigen3::Eigen PRIVATE PkgConfig::LIBZIP PNG::PNG Threads::Threads
  nlohmann_json::nlohmann_json)
# The viewer page template (viewer/dist/viewer-template.html) compiled in, for core/viewer_page.h.
include(${PROJECT_SOURCE_DIR}/viewer/embed.cmake)
ap_embed_viewer_template(ap_core)
