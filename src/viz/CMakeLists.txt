# ap_viz: pictures and the viewer page: the PNG skeleton renderer, plots, the self-contained
# HTML viewer (its three.js template compiled in). Depends on ap_io and libpng.
file(GLOB AP_VIZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_viz STATIC ${AP_VIZ_SOURCES})
ap_target_defaults(ap_viz)
target_link_libraries(ap_viz PUBLIC ap_io ap_core PRIVATE PNG::PNG nlohmann_json::nlohmann_json)
# The viewer page template (viewer/dist/viewer-template.html) compiled in, for viz/viewer_page.h.
include(${PROJECT_SOURCE_DIR}/viewer/embed.cmake)
ap_embed_viewer_template(ap_viz)
