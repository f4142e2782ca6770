// libFuzzer target for the glTF reading side (src/io/gltf.h, CheckGltf: what `avatarposer view`
// accepts): any bytes either pass or throw ap::Error, never crash, and never take long however
// large the sizes they state.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/error.h"
#include "io/gltf.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    ap::CheckGltf(std::string(reinterpret_cast<const char*>(data), size), "fuzz.glb");
  } catch (const ap::Error&) {
  }
  return 0;
}
