# The command-line tool: build/bin/avatarposer <subcommand>. Each subcommand is one
# tools/avatarposer/cmd_*.cc file that registers itself (see command.h).
find_package(CLI11 REQUIRED)
file(GLOB AP_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/avatarposer/*.cc)
add_executable(avatarposer ${AP_TOOL_SOURCES})
ap_target_defaults(avatarposer)
set(AP_TOOL_LIBS ap_offline ap_runtime ap_viz ap_io ap_core nlohmann_json::nlohmann_json
  CLI11::CLI11)
if(TARGET ap_serve)  # liblo is optional: without it, no `avatarposer serve`
  list(APPEND AP_TOOL_LIBS ap_serve)
endif()
target_link_libraries(avatarposer PRIVATE ${AP_TOOL_LIBS})
target_compile_definitions(avatarposer PRIVATE
  AP_DEFAULT_MODEL="${PROJECT_SOURCE_DIR}/models/avatarposer.safetensors")
# train and export run in avatarposer-train, the one binary that links libtorch; avatarposer's
# own train and export hand over to it (cmd_train.cc), so no other command loads libtorch.
if(TARGET ap_train)
  add_executable(avatarposer-train avatarposer/main.cc avatarposer/cmd_train.cc)
  ap_target_defaults(avatarposer-train)
  target_link_libraries(avatarposer-train PRIVATE ap_train ap_offline ap_core CLI11::CLI11)
  add_dependencies(avatarposer avatarposer-train)
endif()

# cmake --install: the tool (and its trainer) in PREFIX/bin, the shipped models in
# PREFIX/share/avatarposer/models, where the tool looks for its default model (engine_flags.cc),
# the training and calibration configs in PREFIX/share/avatarposer/configs.
include(GNUInstallDirs)
install(TARGETS avatarposer RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
if(TARGET avatarposer-train)
  install(TARGETS avatarposer-train RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
file(GLOB AP_SHIPPED_MODELS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/models/*.safetensors)
install(FILES ${AP_SHIPPED_MODELS} ${PROJECT_SOURCE_DIR}/models/README.md
  DESTINATION ${CMAKE_INSTALL_DATADIR}/avatarposer/models)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/configs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/avatarposer/configs)
# The WebXR page that `make web` builds into build-web/ (docs/webxr.md), where `serve --web`
# looks for it: PREFIX/share/avatarposer/web. Installed when it has been built.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/build-web/ DESTINATION ${CMAKE_INSTALL_DATADIR}/avatarposer/web
  OPTIONAL FILES_MATCHING PATTERN "*.html" PATTERN "*.js" PATTERN "*.mjs" PATTERN "*.wasm"
  PATTERN "*.safetensors" PATTERN "CMakeFiles" EXCLUDE PATTERN "third_party" EXCLUDE)
