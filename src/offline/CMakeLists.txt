# ap_offline: retargeting, dataset preparation, windows, evaluation (no libtorch).
# ap_train: the libtorch trainer in src/offline/train (the only libtorch code of the project).
file(GLOB AP_OFFLINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ap_offline STATIC ${AP_OFFLINE_SOURCES})
ap_target_defaults(ap_offline)
target_link_libraries(ap_offline PUBLIC ap_runtime ap_viz ap_io ap_core
  nlohmann_json::nlohmann_json Threads::Threads)

if(AP_WITH_TORCH)
  find_package(Torch QUIET)
  # libtorch's imported targets are directory-scoped; tools/ and bench/ link ap_train too.
  get_property(AP_TORCH_IMPORTED DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(t ${AP_TORCH_IMPORTED})
    set_target_properties(${t} PROPERTIES IMPORTED_GLOBAL TRUE)
  endforeach()
  file(GLOB AP_TRAIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/train/*.cc)
  if(Torch_FOUND AND AP_TRAIN_SOURCES)
    add_library(ap_train STATIC ${AP_TRAIN_SOURCES})
    # libtorch's own headers are not -Werror clean: include them as system headers.
    target_include_directories(ap_train SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
    ap_target_defaults(ap_train)
    target_link_libraries(ap_train PUBLIC ap_offline ap_core nlohmann_json::nlohmann_json ${TORCH_LIBRARIES})
    target_compile_definitions(ap_train PUBLIC AP_HAVE_TORCH=1)
    # Data-parallel training (distributed.cc) includes c10d's Gloo backend, whose headers are
    # libgloo-dev's (libtorch's own library holds the code).
    include(CheckIncludeFileCXX)
    check_include_file_cxx(gloo/algorithm.h AP_HAVE_GLOO_HEADERS)
    if(NOT AP_HAVE_GLOO_HEADERS)
      message(FATAL_ERROR "avatarposer: gloo/algorithm.h not found: run scripts/install-deps.sh "
                          "(it installs libgloo-dev), or configure with -DAP_WITH_TORCH=OFF")
    endif()
    message(STATUS "avatarposer: libtorch ${Torch_VERSION} found, building the trainer")
  elseif(NOT Torch_FOUND)
    # The trainer is part of the product: a build without it is asked for, never silent.
    message(FATAL_ERROR "avatarposer: libtorch not found: run scripts/install-deps.sh (it "
                        "installs libtorch-dev), or configure with -DAP_WITH_TORCH=OFF for a "
                        "build without the trainer")
  endif()
endif()
