// Retargeting any humanoid motion (a BVH take) onto the canonical SMPL-22 skeleton, in SMPL's
// own joint frames: identity is SMPL's rest pose (arms out, palms down, face and feet forward)
// whatever the source rig's joint frames and rest pose. A JointMap names, for each SMPL-22
// joint, the source joint that drives it; each mapped joint's global rotation is the source's
// times a constant offset estimated from the take's world-space geometry (bone directions, the
// pelvis and chest left-right lines, knee and elbow hinge axes, fingers and eyes where the rig
// has them; docs/retarget.md), so turning the source's joint frames changes nothing. Root
// motion is scaled by the height ratio and the floor is put at y = 0.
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
  // Daz-friendly layout), "cmu-31" (the original 31-joint CMU layout, e.g. 01_01.bvh), "smpl"
  // (SMPL-22's own joint names, as `avatarposer convert` writes an AMASS sequence to BVH).
  static JointMap BuiltIn(const std::string& name);
  static std::vector<std::string> BuiltInNames();
  // A JSON file: {"name": "...", "joints": {"pelvis": "Hips", "left_hip": "...", ...}}.
  static JointMap FromJsonFile(const std::string& path);
  // The same from the file's text; `where` names it in error messages.
  static JointMap FromJson(const std::string& text, const std::string& where);
  // The built-in map whose required joints all exist in `skeleton`; throws if none fits.
  static JointMap Detect(const Skeleton& skeleton);
  // A built-in name or a JSON file path.
  static JointMap Resolve(const std::string& name_or_path);
};

struct RetargetOptions {
  // Source units to metres; 0 = automatic (a skeleton taller than 10 units is in centimetres).
  double unit_scale = 0.0;
  // The rig's frames estimated from several of its takes (EstimateRigOffsets), used instead
  // of the take's own estimate; null: estimated from this take.
  const std::array<Mat3, 22>* rig_offsets = nullptr;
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

// The offsets (RetargetResult::offset) of one rig estimated from several of its takes together:
// steadier than one take's, since the rules for what the geometry leaves free then average
// over more motion, and the same for every take of the rig. The takes must share the skeleton
// (RigKey); throws ap::Error otherwise or when there are none.
std::array<Mat3, 22> EstimateRigOffsets(const std::vector<Motion>& takes, const JointMap& map);
// Joint names, parents and offsets as text: takes with the same key are one rig.
std::string RigKey(const Skeleton& skeleton);

// Quality figures of a retargeted take against its source, used by tests and reports.
struct RetargetReport {
  double mean_bone_angle_deg = 0;  // SMPL bones between mapped joints vs the source's bones
  double max_bone_angle_deg = 0;
  // Largest deviation over frames of G_smpl^T G_source from its first-frame value, for the
  // head and both wrists (0 when they carry over exactly up to a constant offset).
  double max_tracker_offset_drift_deg = 0;
  // The convention check. Weighted mean angle between each knee's and elbow's hinge axis, seen
  // in the result's positions, and SMPL's (+X for knees, -Y / +Y for the left / right elbow,
  // in the joint's own frame); small when the limbs bend as SMPL's do.
  double hinge_axis_error_deg = 0;
  // The larger over both hips of |median over frames of the thigh's twist| about its bone
  // (SMPL's rest thigh direction): near 0 in SMPL's convention, 140-180 deg in a rig's own.
  double thigh_twist_deg = 0;
};
RetargetReport EvaluateRetarget(const Motion& source, const RetargetResult& result);

}  // namespace ap
