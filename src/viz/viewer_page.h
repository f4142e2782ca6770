// The motion viewer: one self-contained HTML page (three.js bundled in, no network needed, opens
// from disk) that plays a predicted SMPL-22 motion and optionally its ground truth, side by side
// or overlaid, with the trackers, a time slider, and each predicted joint coloured by its error
// (green to red) with the per-frame MPJPE. The page template is viewer/dist/viewer-template.html
// (built by viewer/build.sh) compiled into ap_core; the data goes in as inline JSON.
#pragma once

#include <string>
#include <vector>

#include "core/motion.h"

namespace ap {

// A tracker's world pose per frame of the predicted motion (e.g. the headset or a controller).
struct ViewerTracker {
  std::string name;
  std::vector<Vec3> positions;
  std::vector<Quat> rotations;
};

// The head and wrist trackers an SMPL-22 motion implies: the global poses of joints 15, 20, 21
// ("head", "left_wrist", "right_wrist"). Throws ap::Error for a non-SMPL-22 motion.
std::vector<ViewerTracker> TrackersOfMotion(const Motion& smpl_motion);

struct ViewerPageOptions {
  std::string title = "AvatarPoser";
  // Start with the skeletons side by side (true) or overlaid (false); the page has a toggle.
  bool side_by_side = true;
  // Joint error (metres) drawn fully red; zero error is green.
  double error_full_red_m = 0.10;
};

// The page's HTML. `gt` may be null; when given it must have pred's number of joints; it is
// resampled to pred's frame rate if needed and both are cut to the shorter one. Each tracker
// needs a pose per predicted frame (or more; extra poses are ignored). Positions are written
// at 0.1 mm. Throws ap::Error for malformed input.
std::string FormatViewerPage(const Motion& pred, const Motion* gt,
                             const std::vector<ViewerTracker>& trackers,
                             const ViewerPageOptions& options = {});
// FormatViewerPage written atomically.
void WriteViewerPage(const std::string& path, const Motion& pred, const Motion* gt,
                     const std::vector<ViewerTracker>& trackers, const std::string& title);
void WriteViewerPage(const std::string& path, const Motion& pred, const Motion* gt,
                     const std::vector<ViewerTracker>& trackers, const ViewerPageOptions& options);

// A page that loads a glTF file, binary .glb or .gltf text with its buffer inlined (the bytes,
// inlined as base64), with three.js's GLTFLoader and plays its first animation: nodes named "gt_*"
// are the ground truth, the others the prediction; trackers are drawn at head and wrist nodes when
// they exist.
std::string FormatGltfViewerPage(const std::string& gltf_bytes,
                                 const ViewerPageOptions& options = {});
void WriteGltfViewerPage(const std::string& path, const std::string& gltf_bytes,
                         const ViewerPageOptions& options = {});

// The page template, as compiled in (its size tells how big every page is at least).
const std::string& ViewerTemplate();

}  // namespace ap
