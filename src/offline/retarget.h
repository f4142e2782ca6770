// Retargeting any humanoid motion (a BVH take) onto the canonical SMPL-22 skeleton.
// A JointMap names, for each SMPL-22 joint, the source joint that drives it. The retargeter
// computes each source rig's rest alignment from its geometry (the source's "T-pose" that
// matches SMPL's rest pose is built by swinging each bone onto SMPL's bone direction), so every
// mapped joint's global rotation is the source's times a constant offset: head and wrist
// orientations carry over exactly up to that offset. Root motion is scaled by the height ratio
// and the floor is put at y = 0.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/motion.h"

namespace ap {

struct JointMap {
  std::string name;
  // source[k]: the source joint name driving SMPL joint k, or "" where the source has none
  // (spine2, neck, collars, feet may be missing; the rest are required).
  std::array<std::string, 22> source;

  // Built-in maps: "bandai" (Bandai Namco dataset-1 and -2), "cmu-daz" (the CMU subset's
  // Daz-friendly layout), "cmu-31" (the original 31-joint CMU layout, e.g. 01_01.bvh).
  static JointMap BuiltIn(const std::string& name);
  static std::vector<std::string> BuiltInNames();
  // A JSON file: {"name": "...", "joints": {"pelvis": "Hips", "left_hip": "...", ...}}.
  static JointMap FromJsonFile(const std::string& path);
  // The built-in map whose required joints all exist in `skeleton`; throws if none fits.
  static JointMap Detect(const Skeleton& skeleton);
  // A built-in name or a JSON file path.
  static JointMap Resolve(const std::string& name_or_path);
};

struct RetargetOptions {
  // Source units to metres; 0 = automatic (a skeleton taller than 10 units is in centimetres).
  double unit_scale = 0.0;
};

struct RetargetResult {
  Motion motion;                     // SMPL-22, metres, floor at y = 0, source frame rate
  double unit_scale = 1.0;           // source units -> metres
  double height_ratio = 1.0;         // SMPL body size / source body size
  std::array<Mat3, 22> offset;       // G_smpl[k] = G_source[map[k]] * offset[k] (mapped joints)
  std::array<int, 22> source_index;  // source joint of each SMPL joint, -1 where none
};

RetargetResult Retarget(const Motion& source, const JointMap& map,
                        const RetargetOptions& options = {});

// Quality figures of a retargeted take against its source, used by tests and reports.
struct RetargetReport {
  double mean_bone_angle_deg = 0;  // SMPL bones between mapped joints vs the source's bones
  double max_bone_angle_deg = 0;
  // Largest deviation over frames of G_smpl^T G_source from its first-frame value, for the
  // head and both wrists (0 when they carry over exactly up to a constant offset).
  double max_tracker_offset_drift_deg = 0;
};
RetargetReport EvaluateRetarget(const Motion& source, const RetargetResult& result);

}  // namespace ap
