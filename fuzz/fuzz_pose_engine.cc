// libFuzzer target for the pose engine (runtime/pose_engine.h) fed arbitrary timestamped frames:
// options and frames come from the input (raw doubles, so NaN, infinities and huge or
// backwards times are common). Options out of range throw ap::Error; anything else must run,
// make a bounded number of model frames per input frame and finite bodies.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>

#include "core/error.h"
#include "runtime/pose_engine.h"
#include "runtime/procedural_pose.h"

namespace {

double Value(FuzzedDataProvider& in, double typical) {
  // Mostly plausible values near `typical`, sometimes any double at all.
  return in.ConsumeBool() ? in.ConsumeFloatingPoint<double>()
                          : typical * in.ConsumeFloatingPointInRange<double>(-2.0, 2.0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  ap::EngineOptions o;
  o.model_fps = in.ConsumeBool() ? Value(in, 60) : 60.0;
  o.reset_gap_s = in.ConsumeBool() ? Value(in, 2) : 2.0;
  o.ease_s = in.ConsumeBool() ? Value(in, 0.25) : 0.25;
  o.ik = in.ConsumeBool();
  o.ik_wrist_rotation = in.ConsumeBool();
  o.floor_ik = in.ConsumeBool();
  o.floor_y = in.ConsumeBool() ? Value(in, 1) : 0.0;
  std::unique_ptr<ap::PoseEngine> engine;
  try {
    engine = ap::MakeProceduralEngine(o);
  } catch (const ap::Error&) {
    return 0;  // options out of range are refused
  }
  const double fps = engine->options().model_fps, gap = engine->options().reset_gap_s;
  if (!(fps >= 1 && fps <= 1000 && gap > 0 && gap <= 60)) std::abort();
  double t = 0;
  long total = 0;
  while (in.remaining_bytes() > 0 && total < 20000) {
    ap::TrackerFrame f;
    t = in.ConsumeBool() ? Value(in, 1e3) : t + in.ConsumeFloatingPointInRange<double>(0, 0.1);
    f.time = t;
    for (int k = 0; k < 3; ++k) {
      ap::TrackerSample& s = f.trackers[static_cast<std::size_t>(k)];
      s.valid = in.ConsumeIntegralInRange<int>(0, 7) != 0;
      for (int c = 0; c < 3; ++c) s.position[c] = Value(in, 1);
      s.rotation = ap::Quat(Value(in, 1), Value(in, 1), Value(in, 1), Value(in, 1));
    }
    const int n = engine->Push(f);
    // A push makes at most the frames of one reset gap (longer gaps restart the stream).
    if (n < 0 || n > static_cast<int>(std::ceil(gap * fps)) + 2) std::abort();
    total += n;
    if (n > 0) {
      for (const ap::Vec3& p : engine->pose().position)
        if (!p.allFinite()) std::abort();
    }
  }
  return 0;
}
