// avatarposer retarget: carry a humanoid BVH take onto the SMPL-22 skeleton, written as BVH.
#include <cstdio>
#include <iostream>

#include "core/error.h"

#include "command.h"
#include "io/bvh.h"
#include "offline/retarget.h"
#include "viz/render.h"

namespace {

// Source (scaled to SMPL size, pelvis on SMPL's pelvis) over the retargeted SMPL-22 body.
void DrawComparison(const ap::Motion& src, const ap::RetargetResult& r,
                    std::vector<std::size_t> frames, const std::string& name,
                    const std::string& png) {
  const std::size_t F = r.motion.num_frames;
  if (frames.empty())
    for (int i = 0; i < 4; ++i) frames.push_back(F * (2 * i + 1) / 8);
  std::vector<std::vector<ap::RenderSkeleton>> rows;
  std::vector<std::string> labels;
  const double scale = r.unit_scale * r.height_ratio;
  for (std::size_t f : frames) {
    if (f >= F)
      throw ap::tool::UsageError("--frames: frame " + std::to_string(f) + " is past the end (" +
                                 std::to_string(F) + " frames)");
    ap::RenderSkeleton s = ap::RenderSkeletonFromMotion(src, f, {230, 120, 30}, scale);
    ap::RenderSkeleton t = ap::RenderSkeletonFromMotion(r.motion, f, {40, 100, 200});
    const ap::Vec3 shift = t.positions[0] - s.positions[r.source_index[0]];
    for (auto& p : s.positions) p += shift;
    rows.push_back({t, s});
    labels.push_back("frame " + std::to_string(f));
  }
  ap::RenderOptions o;
  o.caption = name + ": source (orange) over SMPL-22 (blue)";
  ap::WritePng(png, ap::RenderFilmstrip(rows, o, labels));
  std::printf("%s: drew frames", png.c_str());
  for (std::size_t f : frames) std::printf(" %zu", f);
  std::printf("\n");
}

// How the SMPL frames were found, and what the take's geometry left to the mean-pose rule.
void PrintFrames(const ap::RetargetResult& r, bool asked) {
  const std::vector<std::string>& names = ap::Smpl22().names;
  if (r.frames == ap::RetargetResult::Frames::kKept) {
    std::printf(
        "joint frames: kept, the rig is SMPL-22 in SMPL's rest pose (bones within %.2f deg of "
        "SMPL's, at most %g); the rotations are the take's (--estimate-frames to estimate them)\n",
        r.rest.deg, ap::kSmplRestToleranceDeg);
    return;
  }
  std::printf("joint frames: estimated from the take's geometry (");
  if (asked)
    std::printf("--estimate-frames");
  else if (r.rest.unmapped >= 0)
    std::printf("the map leaves out %s", names[r.rest.unmapped].c_str());
  else
    std::printf("rest pose %.1f deg from SMPL's, at %s", r.rest.deg, names[r.rest.joint].c_str());
  std::printf(")\n");
  if (r.undetermined.empty()) return;
  std::printf(
      "undetermined by the take's geometry, so set from its mean pose (docs/retarget.md):\n");
  for (const ap::UndeterminedRotation& u : r.undetermined) std::printf("  %s\n", u.what.c_str());
}

ap::tool::Registration reg(
    "retarget", "Retarget a humanoid BVH take to the SMPL-22 skeleton (BVH, metres)",
    [](CLI::App& app) {
      auto in = std::make_shared<std::string>();
      auto out = std::make_shared<std::string>();
      auto map = std::make_shared<std::string>("auto");
      auto fps = std::make_shared<double>(0.0);
      app.add_option("input", *in, "source BVH")->required();
      app.add_option("output", *out, "SMPL-22 BVH to write")->required();
      app.add_option("--map", *map, "joint map: auto, bandai, cmu-daz, cmu-31, smpl or a JSON file")
          ->capture_default_str();
      app.add_option("--fps-override", *fps, "use this frame rate instead of the header's");
      auto estimate = std::make_shared<bool>(false);
      app.add_flag("--estimate-frames", *estimate,
                   "estimate the SMPL joint frames from the take's geometry even when the rig "
                   "already is SMPL-22 in SMPL's rest pose (whose rotations are kept otherwise)");
      auto png = std::make_shared<std::string>();
      auto frames = std::make_shared<std::vector<std::size_t>>();
      app.add_option("--png", *png, "also draw source (orange) over SMPL-22 (blue) to this PNG");
      app.add_option("--frames", *frames,
                     "frames to draw with --png (default: 4 spread over the take)")
          ->delimiter(',');
      app.footer(
          "Example:\n  avatarposer retarget /usr/share/assimp/models/BVH/01_01.bvh 01_01-smpl.bvh");
      return [=] {
        ap::BvhReadOptions o;
        o.fps_override = *fps;
        const ap::Motion src = ap::ReadBvhMotion(*in, o);
        const ap::JointMap m =
            *map == "auto" ? ap::JointMap::Detect(src.skeleton) : ap::JointMap::Resolve(*map);
        ap::RetargetOptions ro;
        ro.estimate_frames = *estimate;
        const ap::RetargetResult r = ap::Retarget(src, m, ro);
        ap::WriteBvh(*out, r.motion);
        const ap::RetargetReport q = ap::EvaluateRetarget(src, r);
        if (!png->empty()) DrawComparison(src, r, *frames, *in, *png);
        std::printf(
            "%s: %zu frames at %g Hz, map %s, scale %.4f m/unit; mean bone direction "
            "error %.2f deg; head/wrist offset drift %.1e deg\n"
            "SMPL convention check: knee/elbow hinge axis error %.1f deg, thigh twist %.1f deg "
            "(both near 0 in SMPL's joint frames)\n",
            out->c_str(), r.motion.num_frames, r.motion.fps, m.name.c_str(),
            r.unit_scale * r.height_ratio, q.mean_bone_angle_deg, q.max_tracker_offset_drift_deg,
            q.hinge_axis_error_deg, q.thigh_twist_deg);
        PrintFrames(r, *estimate);
        return 0;
      };
    });
}  // namespace
