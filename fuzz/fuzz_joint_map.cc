// libFuzzer target for the retargeter's JSON joint map (docs/retargeting.md): any text either
// gives a map with every required SMPL-22 joint named, or throws ap::Error.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "core/error.h"
#include "offline/retarget.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const ap::JointMap m = ap::JointMap::FromJson(text, "fuzz.json");
    // The pelvis (and every other required joint) is always mapped.
    if (m.source[0].empty()) std::abort();
  } catch (const ap::Error&) {
  }
  return 0;
}
