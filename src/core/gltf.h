// glTF 2.0 binary (.glb) export of motions: a skin-less node hierarchy (one node per joint, named
// after it, rest translations = skeleton offsets) and one animation (a LINEAR rotation channel per
// joint, a translation channel for the root and for any joint whose translation is animated, key
// k at k / fps). Opens in three.js's GLTFLoader, Blender and other glTF 2.0 viewers. A second
// motion (the ground truth) can ride along in the same file and animation, its node names
// prefixed ("gt_pelvis", ...).
#pragma once

#include <string>

#include "core/motion.h"

namespace ap {

struct GlbOptions {
  // Optional second skeleton in the same scene and animation (e.g. the ground truth).
  const Motion* second = nullptr;
  std::string second_prefix = "gt_";
  // Added to every root translation of the second motion (e.g. (1, 0, 0) to stand it beside).
  Vec3 second_offset = Vec3::Zero();
  std::string animation_name = "motion";
  std::string scene_name = "avatarposer";
};

// The bytes of the .glb file. Throws ap::Error for malformed motions (see CheckMotion in
// core/export.h) and for joint names that clash between the two skeletons.
std::string FormatGlb(const Motion& motion, const GlbOptions& options = {});
// FormatGlb written atomically (temporary file, then rename): on failure (ap::Error naming the
// path) an existing file is left as it was.
void WriteGlb(const std::string& path, const Motion& motion, const GlbOptions& options = {});

}  // namespace ap
