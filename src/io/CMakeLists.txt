# ap_io: the file formats: BVH, NPY/NPZ, AMASS, SMPL model.npz, glTF, the motion export helpers.
# Depends on ap_core and libzip (NPZ), nlohmann-json (glTF).
file(GLOB AP_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_io STATIC ${AP_IO_SOURCES})
ap_target_defaults(ap_io)
target_link_libraries(ap_io PUBLIC ap_core PRIVATE PkgConfig::LIBZIP nlohmann_json::nlohmann_json)
