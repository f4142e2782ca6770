# Benchmarks: every bench/*.cc becomes an executable in bin/ linked with Google Benchmark
# (scripts/install-deps.sh installs it; -DAP_BENCH=OFF leaves the benchmarks out) and the project
# libraries. bench_train*.cc need the libtorch trainer (ap_train).
find_package(benchmark REQUIRED)
file(GLOB AP_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
foreach(src ${AP_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(name MATCHES "^bench_train" AND NOT TARGET ap_train)
    continue()
  endif()
  add_executable(${name} ${src})
  ap_target_defaults(${name})
  set(libs benchmark::benchmark ap_offline ap_runtime ap_core)
  if(TARGET ap_train)  # bench_runtime then times libtorch's forward beside the runtime's
    list(APPEND libs ap_train)
  endif()
  target_link_libraries(${name} PRIVATE ${libs})
  if(name STREQUAL "bench_knn")  # compares the KNN's search with the system BLAS, when found
    find_package(BLAS QUIET)
    if(BLAS_FOUND)
      target_link_libraries(${name} PRIVATE ${BLAS_LIBRARIES})
      target_compile_definitions(${name} PRIVATE AP_HAVE_CBLAS=1)
    endif()
  endif()
endforeach()
