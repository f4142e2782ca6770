// avatarposer retarget: carry a humanoid BVH take onto the SMPL-22 skeleton, written as BVH.
#include <iostream>

#include "command.h"
#include "core/bvh.h"
#include "offline/retarget.h"

namespace {
ap::tool::Registration reg(
    "retarget", "Retarget a humanoid BVH take to the SMPL-22 skeleton (BVH, metres)",
    [](CLI::App& app) {
      auto in = std::make_shared<std::string>();
      auto out = std::make_shared<std::string>();
      auto map = std::make_shared<std::string>("auto");
      auto fps = std::make_shared<double>(0.0);
      app.add_option("input", *in, "source BVH")->required()->check(CLI::ExistingFile);
      app.add_option("output", *out, "SMPL-22 BVH to write")->required();
      app.add_option("--map", *map, "joint map: auto, bandai, cmu-daz, cmu-31 or a JSON file")
          ->capture_default_str();
      app.add_option("--fps-override", *fps, "use this frame rate instead of the header's");
      app.footer(
          "Example:\n  avatarposer retarget /usr/share/assimp/models/BVH/01_01.bvh 01_01-smpl.bvh");
      return [=] {
        ap::BvhReadOptions o;
        o.fps_override = *fps;
        const ap::Motion src = ap::ReadBvhMotion(*in, o);
        const ap::JointMap m =
            *map == "auto" ? ap::JointMap::Detect(src.skeleton) : ap::JointMap::Resolve(*map);
        const ap::RetargetResult r = ap::Retarget(src, m, {});
        ap::WriteBvh(*out, r.motion);
        const ap::RetargetReport q = ap::EvaluateRetarget(src, r);
        std::printf(
            "%s: %zu frames at %g Hz, map %s, scale %.4f m/unit; mean bone direction "
            "error %.2f deg; head/wrist offset drift %.1e deg\n",
            out->c_str(), r.motion.num_frames, r.motion.fps, m.name.c_str(),
            r.unit_scale * r.height_ratio, q.mean_bone_angle_deg, q.max_tracker_offset_drift_deg);
        return 0;
      };
    });
}  // namespace
