# The C# bindings (bindings/csharp) under Mono: csharp_build compiles them and writes a real take's
# data with the native tool (build.sh, the fixture), then one ctest per case of Tests.cs runs
# against build/lib's libavatarposer.so; csharp_unity_package assembles the Unity package
# (bindings/unity/pack.sh) and checks it. csharp_layout_c prints the C structs' layout for the
# layout case.
add_executable(csharp_layout_c layout.c)
target_include_directories(csharp_layout_c PRIVATE ${PROJECT_SOURCE_DIR}/include)

find_program(AP_MONO mono)
if(NOT AP_MONO)
  set(AP_MONO mono) # the fixture fails and says so
endif()
set(dir ${CMAKE_CURRENT_BINARY_DIR}/out)
add_test(NAME csharp_build
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/build.sh ${PROJECT_SOURCE_DIR} $<TARGET_FILE:avatarposer> ${dir})
set_tests_properties(csharp_build PROPERTIES FIXTURES_SETUP csharp TIMEOUT 120)
foreach(case layout take unity errors calibration multi joints bones noalloc)
  add_test(NAME csharp_${case}
    COMMAND ${AP_MONO} ${dir}/AvatarPoserTests.exe ${case} ${PROJECT_SOURCE_DIR} ${dir}
            $<TARGET_FILE:csharp_layout_c>)
  set_tests_properties(csharp_${case} PROPERTIES FIXTURES_REQUIRED csharp TIMEOUT 120
    ENVIRONMENT LD_LIBRARY_PATH=$<TARGET_FILE_DIR:avatarposer_shared>)
endforeach()
add_test(NAME csharp_unity_package
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/unity_package.sh ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(csharp_unity_package PROPERTIES TIMEOUT 120)
