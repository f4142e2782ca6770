// libFuzzer target: the safetensors reader must reject or accept any bytes without crashing,
// every tensor it accepts must be readable as floats, and its "smoothing" metadata (the output
// filter, runtime/smoothing.h) must parse or be rejected cleanly.
#include <cstddef>
#include <cstdint>

#include "core/error.h"
#include "core/safetensors.h"
#include "runtime/smoothing.h"
#include "runtime/weights_metadata.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    ap::SafeTensors st = ap::SafeTensors::Parse(data, size, "fuzz");
    for (const std::string& name : st.Names()) {
      const auto& e = st.Info(name);
      if (e.numel() > (1 << 22)) continue;
      volatile float sink = 0;
      for (float f : st.Floats(name)) sink = sink + f;
    }
    const ap::SmoothingParams p = ap::ReadSmoothing(st.metadata(), "fuzz");
    if (ap::ParseSmoothing(ap::SmoothingToString(p)).enabled() != p.enabled()) __builtin_trap();
  } catch (const ap::Error&) {
  }
  return 0;
}
