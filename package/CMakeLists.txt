# libavatarposer, the installable library: the runtime and the small core (ap_runtime, ap_core:
# no libzip, libpng or viewer) behind the C API of include/avatarposer/avatarposer.h, as
#   libavatarposer.so (SONAME libavatarposer.so.0; exports the ap_* functions only) and
#   libavatarposer.a (its users also link the C++ runtime: -lstdc++ -lm).
# `cmake --install BUILD --prefix P` puts the header, both libraries, the CMake package
# (find_package(avatarposer): avatarposer::avatarposer, avatarposer::avatarposer_static) and the
# pkg-config files (avatarposer, avatarposer-static) under P. tests/install/install_test.sh
# builds and runs examples/c and examples/cmake against such a tree.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# The objects of ap_runtime and ap_core, compiled once (hidden visibility, ap_library_visibility).
set(AP_LIB_OBJECTS $<TARGET_OBJECTS:ap_runtime> $<TARGET_OBJECTS:ap_core>)
set(AP_LIB_INCLUDE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)

# What a static link adds to a C program: the C++ compiler's own libraries (libstdc++, libm)
# less those every C link has.
set(AP_LIB_PRIVATE_LIBS ${CMAKE_CXX_IMPLICIT_LINK_LIBRARIES})
if(CMAKE_C_IMPLICIT_LINK_LIBRARIES)
  list(REMOVE_ITEM AP_LIB_PRIVATE_LIBS ${CMAKE_C_IMPLICIT_LINK_LIBRARIES})
endif()
list(REMOVE_DUPLICATES AP_LIB_PRIVATE_LIBS)

add_library(avatarposer_shared SHARED ${AP_LIB_OBJECTS})
set(AP_LIB_MAP ${CMAKE_CURRENT_SOURCE_DIR}/libavatarposer.map)
set_target_properties(avatarposer_shared PROPERTIES OUTPUT_NAME avatarposer
  EXPORT_NAME avatarposer VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  LINKER_LANGUAGE CXX LINK_DEPENDS ${AP_LIB_MAP})
target_link_options(avatarposer_shared PRIVATE -Wl,--version-script=${AP_LIB_MAP}
  -Wl,--no-undefined)
target_include_directories(avatarposer_shared INTERFACE ${AP_LIB_INCLUDE})

add_library(avatarposer_static STATIC ${AP_LIB_OBJECTS})
set_target_properties(avatarposer_static PROPERTIES OUTPUT_NAME avatarposer
  EXPORT_NAME avatarposer_static LINKER_LANGUAGE CXX)
target_include_directories(avatarposer_static INTERFACE ${AP_LIB_INCLUDE})
target_compile_definitions(avatarposer_static INTERFACE AP_STATIC)
target_link_libraries(avatarposer_static INTERFACE ${AP_LIB_PRIVATE_LIBS})

install(TARGETS avatarposer_shared avatarposer_static EXPORT avatarposerTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/include/avatarposer/avatarposer.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/avatarposer)

set(AP_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/avatarposer)
install(EXPORT avatarposerTargets NAMESPACE avatarposer:: DESTINATION ${AP_CMAKE_DIR})
configure_package_config_file(avatarposerConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/avatarposerConfig.cmake INSTALL_DESTINATION ${AP_CMAKE_DIR})
# 0.x: a new minor version may change the ABI.
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/avatarposerConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/avatarposerConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/avatarposerConfigVersion.cmake DESTINATION ${AP_CMAKE_DIR})

# pkg-config files. Their prefix is the one cmake --install is given (--prefix P), known only
# when installing: configured here with everything else, finished by the install script.
set(AP_PC_DIR ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
set(AP_PC_PREFIX "@AP_PC_PREFIX@")
set(AP_PC_LIBS_PRIVATE "")
foreach(lib ${AP_LIB_PRIVATE_LIBS})
  string(APPEND AP_PC_LIBS_PRIVATE " -l${lib}")
endforeach()
string(STRIP "${AP_PC_LIBS_PRIVATE}" AP_PC_LIBS_PRIVATE)
foreach(pc avatarposer avatarposer-static)
  set(in ${CMAKE_CURRENT_BINARY_DIR}/${pc}.pc.in)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/install/${pc}.pc)
  configure_file(${pc}.pc.in ${in} @ONLY)
  install(CODE "set(AP_PC_PREFIX \"\${CMAKE_INSTALL_PREFIX}\")\nconfigure_file(\"${in}\" \"${out}\" @ONLY)")
  install(FILES ${out} DESTINATION ${AP_PC_DIR})
endforeach()
