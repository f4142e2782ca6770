// `avatarposer view`: writes the self-contained motion viewer page (viz/viewer_page.h), which
// opens from disk in any browser: the prediction, optionally the ground truth (side by side or
// overlaid, joints coloured by error, per-frame MPJPE), the head and wrist trackers.
//   avatarposer view PRED.bvh [--gt GT.bvh] --out page.html [--title T] [--overlay]
//   avatarposer view MOTION.glb --out page.html       (a .glb or .gltf from `avatarposer convert`)
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "core/error.h"
#include "core/motion.h"
#include "io/export.h"
#include "io/gltf.h"
#include "offline/metrics.h"
#include "viz/viewer_page.h"

namespace ap::tool {
namespace {

struct Args {
  double scale = 0;  // 0: guess each BVH file's unit
  std::string in, gt, out, title;
  bool overlay = false;
  bool no_trackers = false;
  double fps = 0.0;
  double full_red_cm = 10.0;
};

int Run(const Args& a) {
  ViewerPageOptions o;
  o.side_by_side = !a.overlay;
  o.error_full_red_m = a.full_red_cm / 100.0;
  const std::string ext = FileExtension(a.in);
  if (ext == ".glb" || ext == ".gltf") {
    if (!a.gt.empty())
      throw UsageError("--gt does not go with a " + ext +
                       " (put the ground truth in it: avatarposer convert PRED OUT" + ext +
                       " --gt GT)");
    o.title = a.title.empty() ? ap::tool::BaseName(a.in) : a.title;
    WriteGltfViewerPage(a.out, ReadGltfFile(a.in), o);
    std::printf("wrote %s: %s through GLTFLoader\n", a.out.c_str(), a.in.c_str());
    return 0;
  }
  const Motion pred = ReadMotionFile(a.in, a.fps, a.scale);
  Motion gt;
  if (!a.gt.empty()) {
    gt = ReadMotionFile(a.gt, a.fps, a.scale);
    if (gt.num_frames > 0 && std::abs(gt.fps - pred.fps) > 1e-6 * pred.fps)
      gt = Resample(gt, pred.fps);
  }
  const Motion* gtp = a.gt.empty() ? nullptr : &gt;
  // The trackers are the inputs: the ground truth's head and wrists (the prediction's without).
  std::vector<ViewerTracker> trackers;
  const Motion& source = gtp ? gt : pred;
  if (!a.no_trackers && IsSmpl22Skeleton(source.skeleton)) trackers = TrackersOfMotion(source);
  o.title = !a.title.empty() ? a.title
            : gtp            ? ap::tool::BaseName(a.in) + " vs " + ap::tool::BaseName(a.gt)
                             : ap::tool::BaseName(a.in);
  WriteViewerPage(a.out, pred, gtp, trackers, o);
  std::printf("wrote %s: %zu frames at %g Hz, %d joints", a.out.c_str(), pred.num_frames, pred.fps,
              pred.num_joints());
  if (gtp && IsSmpl22Skeleton(pred.skeleton) && IsSmpl22Skeleton(gt.skeleton)) {
    const SequenceMetrics m = CompareMotions(a.in, pred, gt);
    std::printf(", MPJPE %.2f cm, MPJRE %.2f deg over %zu frames", m.mpjpe_cm, m.mpjre_deg,
                m.frames);
  }
  std::printf("\n");
  return 0;
}

Registration reg(
    "view", "Write a self-contained HTML page that plays a motion (and its ground truth)",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      app.add_option("input", a->in,
                     "prediction: .bvh (SMPL-22 for trackers), AMASS .npz, .glb or .gltf")
          ->required();
      app.add_option("--scale", a->scale,
                     "metres per BVH unit (0.01 for centimetres; default: guessed from the "
                     "skeleton's size among m, cm, mm, inch and the CMU-ASF unit)")
          ->check(ap::tool::FiniteRange(1e-300, 1e300));
      app.add_option("--gt", a->gt, "ground truth (.bvh or .npz, same skeleton)");
      app.add_option("--out,-o", a->out, "HTML page to write")->required();
      app.add_option("--title", a->title, "page title (default: the file names)");
      app.add_flag("--overlay", a->overlay, "start with the skeletons overlaid, not side by side");
      app.add_flag("--no-trackers", a->no_trackers, "do not draw the head and wrist trackers");
      app.add_option("--fps-override", a->fps, "frame rate of the input files")
          ->check(ap::tool::FiniteRange(1e-300, 1e300));
      app.add_option("--error-scale", a->full_red_cm, "joint error drawn fully red, cm")
          ->check(ap::tool::FiniteRange(1e-300, 1e300))
          ->capture_default_str();
      app.footer(
          "Example:\n"
          "  avatarposer retarget take.bvh take-smpl.bvh\n"
          "  avatarposer run --input take.bvh --out pred.bvh\n"
          "  avatarposer view pred.bvh --gt take-smpl.bvh --out view.html");
      return [a] { return Run(*a); };
    });

}  // namespace
}  // namespace ap::tool
