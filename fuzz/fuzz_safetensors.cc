// libFuzzer target: the safetensors reader must reject or accept any bytes without crashing,
// and every tensor it accepts must be readable as floats.
#include <cstddef>
#include <cstdint>

#include "core/error.h"
#include "core/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    ap::SafeTensors st = ap::SafeTensors::Parse(data, size, "fuzz");
    for (const std::string& name : st.Names()) {
      const auto& e = st.Info(name);
      if (e.numel() > (1 << 22)) continue;
      volatile float sink = 0;
      for (float f : st.Floats(name)) sink = sink + f;
    }
  } catch (const ap::Error&) {
  }
  return 0;
}
