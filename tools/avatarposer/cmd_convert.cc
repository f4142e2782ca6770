// `avatarposer convert`: converts a motion between formats, chosen by the output's extension.
//   avatarposer convert IN.{bvh,npz} OUT.{bvh,glb,gltf,npz} [--fps F] [--gt GT.{bvh,npz}]
// IN is a BVH (an SMPL-22 one, as `retarget` and `run` write, for .npz output) or an AMASS .npz.
// .glb / .gltf: glTF 2.0 skinned armature + animation (io/gltf.h), optionally with a "gt_"
// skeleton; .npz: AMASS-style SMPL parameters (io/export.h); .bvh: BVH at any frame rate.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "command.h"
#include "core/error.h"
#include "core/motion.h"
#include "io/bvh.h"
#include "io/export.h"
#include "io/gltf.h"

namespace ap::tool {
namespace {

struct Args {
  double scale = 1.0;
  std::string in, out, gt;
  double fps = 0.0;
  double in_fps = 0.0;
  std::vector<double> gt_offset;
  int pose_columns = 66;
};

int Run(const Args& a) {
  const std::string ext = FileExtension(a.out);
  const bool gltf = ext == ".glb" || ext == ".gltf";
  if (ext != ".bvh" && ext != ".npz" && !gltf) {
    std::fprintf(stderr,
                 "avatarposer convert: %s: unknown output type '%s' (.bvh, .glb, .gltf, .npz)\n",
                 a.out.c_str(), ext.c_str());
    return 2;
  }
  if (!a.gt.empty() && !gltf) {
    std::fprintf(stderr, "avatarposer convert: --gt is for .glb and .gltf output only\n");
    return 2;
  }
  Motion m = ReadMotionFile(a.in, a.in_fps, a.scale);
  if (m.num_frames == 0) throw Error(a.in + ": no frames");
  if (a.fps > 0) m = Resample(m, a.fps);
  if (ext == ".bvh") {
    WriteBvh(a.out, m);
  } else if (gltf) {
    GltfOptions o;
    Motion gt;
    if (!a.gt.empty()) {
      gt = ReadMotionFile(a.gt, a.in_fps, a.scale);
      if (gt.num_frames > 0 && std::abs(gt.fps - m.fps) > 1e-9 * m.fps) gt = Resample(gt, m.fps);
      o.second = &gt;
      if (a.gt_offset.size() == 3)
        o.second_offset = Vec3(a.gt_offset[0], a.gt_offset[1], a.gt_offset[2]);
    }
    WriteGltf(a.out, m, o);
  } else {
    if (!IsSmpl22Skeleton(m.skeleton))
      throw Error(a.in +
                  ": .npz output needs an SMPL-22 motion (22 joints, SMPL parents); this "
                  "one has " +
                  std::to_string(m.num_joints()) +
                  " joints: run `avatarposer retarget` on it first");
    AmassExportOptions o;
    o.pose_columns = a.pose_columns;
    WriteAmassNpz(a.out, m, o);
  }
  std::printf("%s: %zu frames at %g Hz, %d joints -> %s\n", a.in.c_str(), m.num_frames, m.fps,
              m.num_joints(), a.out.c_str());
  return 0;
}

Registration reg(
    "convert", "Convert a motion (.bvh, AMASS .npz) to .bvh, .glb / .gltf (glTF) or .npz (AMASS)",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      app.add_option("input", a->in, "motion to read: .bvh or AMASS .npz")->required();
      app.add_option("output", a->out, "file to write; its extension picks the format")->required();
      app.add_option("--fps", a->fps, "resample to this frame rate (slerp)")
          ->check(ap::tool::FiniteRange(1e-300, 1e300));
      app.add_option("--fps-override", a->in_fps,
                     "input frame rate: replaces a BVH header's; for .npz keeps every "
                     "round(source/override)-th frame")
          ->check(ap::tool::FiniteRange(1e-300, 1e300));
      app.add_option("--scale", a->scale,
                     "metres per BVH unit (0.01 for centimetres; CMU-ASF takes: 0.0564)")
          ->check(ap::tool::FiniteRange(1e-300, 1e300));
      app.add_option("--gt", a->gt, "glTF only: a second (ground-truth) motion, nodes gt_*");
      app.add_option("--gt-offset", a->gt_offset, "glTF only: shift of the ground truth, x,y,z m")
          ->delimiter(',')
          ->expected(3);
      app.add_option("--pose-columns", a->pose_columns,
                     ".npz only: poses columns, 66 (body), 72 (SMPL) or 156 (SMPL+H)")
          ->check(CLI::IsMember({66, 72, 156}));
      app.footer(
          "Examples:\n"
          "  avatarposer retarget /usr/share/assimp/models/BVH/01_01.bvh take.bvh\n"
          "  avatarposer convert take.bvh take.glb\n"
          "  avatarposer convert take.bvh take.gltf --gt truth.bvh --gt-offset 1,0,0\n"
          "  avatarposer convert take.bvh take.npz\n"
          "  avatarposer convert take.npz take-30.bvh --fps 30");
      return [a] { return Run(*a); };
    });

}  // namespace
}  // namespace ap::tool
