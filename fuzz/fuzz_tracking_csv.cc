// libFuzzer target: the tracking CSV parser must reject or accept any bytes without crashing,
// and what it accepts must format and parse back to the same frame count.
#include <cstdint>
#include <cstdlib>
#include <string>

#include "core/error.h"
#include "runtime/tracking_csv.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const ap::TrackingData d = ap::ParseTrackingCsv(text, "fuzz");
    const ap::TrackingData e = ap::ParseTrackingCsv(ap::FormatTrackingCsv(d), "again");
    if (e.frames.size() != d.frames.size() || e.num_trackers != d.num_trackers) std::abort();
  } catch (const ap::Error&) {
  }
  return 0;
}
