// libFuzzer target for the BVH reader: any input either parses or throws ap::Error; a parsed
// file must format, parse back with the same layout, and format to the same hierarchy again.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "core/error.h"
#include "io/bvh.h"

namespace {

void Check(bool ok) {
  if (!ok) std::abort();  // the writer and the reader disagree
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  ap::BvhFile a;
  try {
    ap::BvhReadOptions options;
    if (size > 0 && data[0] == 'h') options.scale = 0.01;  // also exercise scaling now and then
    a = ap::ParseBvh(text, "fuzz.bvh", options);
  } catch (const ap::Error&) {
    return 0;
  }
  // Everything derived from a parsed file must be usable.
  std::vector<ap::Vec3> positions;
  a.motion.GlobalPose(nullptr, &positions);
  (void)a.motion.duration();

  ap::BvhWriteOptions exact;
  exact.precision = 17;
  // Formatting a parsed file must not throw (an escaping exception is a finding).
  const std::string out = ap::FormatBvh(a, exact);
  const ap::BvhFile b = ap::ParseBvh(out, "reparse.bvh");  // throws (and fails) if unreadable
  Check(b.motion.num_frames == a.motion.num_frames);
  Check(b.motion.skeleton.names == a.motion.skeleton.names);
  Check(b.motion.skeleton.parents == a.motion.skeleton.parents);
  Check(b.joints.size() == a.joints.size());
  for (std::size_t j = 0; j < a.joints.size(); ++j) {
    Check(b.joints[j].channels == a.joints[j].channels);
    Check(b.joints[j].has_end_site == a.joints[j].has_end_site);
  }
  // The hierarchy text is reproduced exactly (17 digits round-trip every offset); the frame
  // lines may differ in the last digit (Euler -> matrix -> Euler is not bit-exact).
  const std::string again = ap::FormatBvh(b, exact);
  const std::size_t motion = out.find("\nMOTION\n");
  Check(motion != std::string::npos && again.compare(0, motion, out, 0, motion) == 0);
  return 0;
}
