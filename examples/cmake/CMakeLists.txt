# A CMake project on the installed avatarposer (the README's "The C API"):
#   cmake -S examples/cmake -B build-example -DCMAKE_PREFIX_PATH=PREFIX
#   cmake --build build-example
#   build-example/avatarposer-example models/avatarposer.safetensors
# avatarposer::avatarposer is the shared libavatarposer.so, avatarposer::avatarposer_static the
# archive (with the C++ runtime it needs). Built and run by tests/install/install_test.sh.
cmake_minimum_required(VERSION 3.20)
project(avatarposer_example LANGUAGES C CXX)

find_package(avatarposer 0.1 REQUIRED)

add_executable(avatarposer-example main.cpp)
target_link_libraries(avatarposer-example PRIVATE avatarposer::avatarposer)

# The C99 example (examples/c) on the static archive.
add_executable(avatarposer-example-c-static ../c/main.c)
set_target_properties(avatarposer-example-c-static PROPERTIES C_STANDARD 99
  C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_link_libraries(avatarposer-example-c-static PRIVATE avatarposer::avatarposer_static)
