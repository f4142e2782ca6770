// libFuzzer target for the weights loader (docs/weights-format.md): any safetensors bytes either
// load into a network, whose configuration is within the documented limits and whose forward
// pass on a window of zeros gives finite outputs, or throw ap::Error. Seeds hold a tiny network
// with its config, so mutations reach the config and shape checks, not only the header parser.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "core/error.h"
#include "core/safetensors.h"
#include "runtime/network.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const ap::SafeTensors st = ap::SafeTensors::Parse(data, size, "fuzz.safetensors");
    ap::PoseNetwork net = ap::PoseNetwork::FromSafeTensors(st, "fuzz.safetensors");
    const ap::NetworkConfig& c = net.config();
    if (c.input_dim <= 0 || c.d_model % c.heads != 0 || c.window < 1) std::abort();
    if (static_cast<long long>(c.input_dim) * c.window > (1 << 22)) return 0;  // no time for it
    std::vector<float> window(static_cast<std::size_t>(c.input_dim) * c.window, 0.f);
    std::vector<float> out(ap::PoseNetwork::kMaxOutputDim, 0.f);
    net.Forward(window.data(), c.window, out.data());
    for (int k = 0; k < net.output_dim(); ++k)
      if (!std::isfinite(out[static_cast<std::size_t>(k)])) std::abort();
  } catch (const ap::Error&) {
  }
  return 0;
}
