# libFuzzer targets, one per file parser: fuzz/fuzz_<name>.cc -> build-fuzz/bin/fuzz_<name>,
# seeds in fuzz/seeds/<name>/ (binary ones as NAME.b64, decoded by make fuzz). Built with
# clang (make build-fuzz), run by make fuzz.
file(GLOB AP_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cc)
foreach(src ${AP_FUZZERS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  ap_target_defaults(${name})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE ap_serve ap_offline ap_runtime ap_io ap_core)
endforeach()
# The trainer's configuration without libtorch: its parser and the synthetic source it names.
target_sources(fuzz_train_config PRIVATE ${PROJECT_SOURCE_DIR}/src/offline/train/config.cc
  ${PROJECT_SOURCE_DIR}/src/offline/train/synthetic_source.cc)
