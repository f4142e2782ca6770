// Retargeting any humanoid motion (a BVH take) onto the canonical SMPL-22 skeleton, in SMPL's
// own joint frames: identity is SMPL's rest pose (arms out, palms down, face and feet forward)
// whatever the source rig's joint frames and rest pose. A JointMap names, for each SMPL-22
// joint, the source joint that drives it; each mapped joint's global rotation is the source's
// times a constant offset estimated from the take's world-space geometry (bone directions, the
// pelvis and chest left-right lines, knee and elbow hinge axes, fingers and eyes where the rig
// has them; docs/retarget.md), so turning the source's joint frames changes nothing. A rig that
// already is SMPL-22 in SMPL's rest pose (any body shape) keeps its frames, and so its rotations,
// unless the frames are asked to be estimated. Root motion is scaled by the height ratio and the
// floor is put at y = 0.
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
  // Estimate the frames from the take's geometry even where the source rig already is SMPL-22
  // in SMPL's rest pose (MeasureSmplRest within kSmplRestToleranceDeg), whose frames are
  // otherwise kept as they are (offsets identity: the take's rotations come back unchanged).
  // Not with rig_offsets.
  bool estimate_frames = false;
};

// How far a rig's rest pose (its zero pose, all rotations identity) is from SMPL-22's: the
// largest angle between a mapped joint's rest bone (from its nearest mapped ancestor, through any
// joints between) and SMPL-22's, and that joint (180 deg for a bone of no length). Bone lengths
// do not enter: any body shape of SMPL is in SMPL's rest pose. A rig is SMPL-22 in SMPL's rest
// pose when it maps all 22 joints and deg is within kSmplRestToleranceDeg.
struct SmplRestDeviation {
  double deg = 0;
  int joint = -1;     // SMPL-22 joint at that bone's end
  int unmapped = -1;  // an SMPL-22 joint the map leaves out, -1 when none
};
SmplRestDeviation MeasureSmplRest(const Skeleton& skeleton, const JointMap& map);
// Up to this many degrees a rig is SMPL-22 in SMPL's rest pose: room for the bones other body
// shapes turn, not for an A-pose (arms 30-45 deg down) or a straight spine (26 deg at spine3).
constexpr double kSmplRestToleranceDeg = 10.0;

// A rotation of one joint's SMPL frame that the take's geometry leaves (nearly) free, so that the
// "mean pose is SMPL's rest" rule decided it (docs/retarget.md): a twist with a hinge that hardly
// bends (straight arms or legs), a bone's roll that nothing in the rig shows, a joint with nothing
// mapped beyond it (toes, fingers, eyes).
struct UndeterminedRotation {
  int joint = -1;            // SMPL-22 joint
  int free_axes = 1;         // 1: a rotation about `axis`; 2: all but one; 3: the whole frame
  Vec3 axis = Vec3::Zero();  // in SMPL's joint frame, when free_axes == 1
  bool twist = false;        // that axis is along the joint's bone
  double rule_share = 1;     // the part of the decision the rule took, 0..1
  std::string what;          // the joint, what is free and why, in words
};

struct RetargetResult {
  Motion motion;                     // SMPL-22, metres, floor at y = 0, source frame rate
  double unit_scale = 1.0;           // source units -> metres
  double height_ratio = 1.0;         // SMPL body size / source body size
  std::array<Mat3, 22> offset;       // G_smpl[k] = G_source[map[k]] * offset[k] (mapped joints)
  std::array<int, 22> source_index;  // source joint of each SMPL joint, -1 where none
  // How the offsets were found: kept (identity: the rig is SMPL's, see rest), estimated from the
  // take, or given (RetargetOptions::rig_offsets).
  enum class Frames { kKept, kEstimated, kGiven } frames = Frames::kEstimated;
  SmplRestDeviation rest;  // the rig's rest pose against SMPL's
  // Estimated frames only: what the take's geometry left to the rule, root to leaves.
  std::vector<UndeterminedRotation> undetermined;
};

RetargetResult Retarget(const Motion& source, const JointMap& map,
                        const RetargetOptions& options = {});

// The offsets (RetargetResult::offset) of one rig estimated from several of its takes together:
// steadier than one take's, since the rules for what the geometry leaves free then average
// over more motion, and the same for every take of the rig. Identity for a rig that is SMPL-22 in
// SMPL's rest pose (its frames are kept, as Retarget keeps them). The takes must share the
// skeleton (RigKey); throws ap::Error otherwise or when there are none.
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
