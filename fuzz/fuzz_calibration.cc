// libFuzzer target for calibration files (docs/calibration.md): any text either parses into a
// calibration whose sizes and offsets are within the documented limits, or throws ap::Error.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "core/error.h"
#include "runtime/calibration.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const ap::Calibration c = ap::ParseCalibration(text, "fuzz.json");
    const double scale = c.BodyScale(), arms = c.ArmFactor();
    if (!std::isfinite(scale) || !(scale > 0) || !std::isfinite(arms) || !(arms > 0)) std::abort();
  } catch (const ap::Error&) {
  }
  return 0;
}
