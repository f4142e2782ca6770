// Calibration between a user's tracked devices and the model's SMPL-22 body: fixed
// device-to-joint offsets (headset eyes -> head joint, controller grip -> wrist), the user's size
// (height and arm span, or a T-pose capture) scaling the input to SMPL size and the body back.
// Everything here works in the project frame (right-handed, +Y up, metres; a body at rest faces
// +Z with its left along +X); serve's coordinate conversion (src/serve/coords.h) runs before it.
// Defaults and their sources: docs/serve.md; the config file: configs/calibration.json.
#pragma once

#include <string>
#include <vector>

#include "core/rotation.h"
#include "runtime/tracking.h"

namespace ap {

// A device's rigid offset to the joint it tracks: joint rotation = device rotation * rotation,
// joint position = device position + joint rotation * offset (offset in the joint's frame).
struct DeviceToJoint {
  Quat rotation = Quat::Identity();
  Vec3 offset = Vec3::Zero();
};

// SMPL-22's size at rest with the floor at the feet (the lower of the two foot joints, 10/11).
struct BodySize {
  double head_height = 0;  // head joint (15) above the floor, m
  double wrist_span = 0;   // left wrist (20) to right wrist (21), T-pose, m
};
BodySize Smpl22Size();

// Anthropometric estimates (Drillis & Contini segment proportions: eye height ~0.936 x stature,
// hand length ~0.108 x stature) from a stature and a fingertip-to-fingertip arm span to the
// head-joint height and wrist span that calibration compares with SMPL's. arm_span <= 0: the
// span stays unknown (0), so the arms scale with the height.
BodySize UserSizeFromStature(double stature_m, double arm_span_m);

struct Calibration {
  // The user's size; head_height <= 0 means unknown (no scaling: the user is SMPL-sized),
  // wrist_span <= 0 means the arms scale with the height.
  BodySize user;
  double floor_height = 0;  // the floor's y in the input frame (0 for an OpenXR STAGE space)
  // Device offsets, trackers in TrackerFrame order: head, left wrist, right wrist, pelvis.
  std::array<DeviceToJoint, 4> devices = DefaultDevices();

  // Head: the head joint 0.07 m below and 0.09 m behind the HMD origin (the eyes) in the HMD
  // frame; wrists: 0.10 m from the grip towards the elbow, with the grip's axes (OpenXR
  // /input/grip/pose) turned onto SMPL's wrist axes; pelvis: none. All estimates (docs/serve.md).
  static std::array<DeviceToJoint, 4> DefaultDevices();
  // The default head, with tracked hands instead of controllers: the wrists are the hand
  // joints' "wrist" poses (WebXR XRHand, OpenXR XR_EXT_hand_tracking), turned onto SMPL's axes.
  static Calibration XrHands();
  // No device offsets and an SMPL-sized user: the trackers already are the joints' poses (what
  // the pose engine assumes without a calibration; a T-pose capture then starts from this).
  static Calibration JointPoses();

  // Throws ap::Error saying which value is wrong: non-finite numbers, a zero device rotation, an
  // offset over 1 m, a head height outside [0.3, 3] m or a wrist span outside [0.2, 3.5] m
  // (<= 0: unknown), a floor beyond 100 m.
  void Validate() const;
  // User size / SMPL size (1 when the user's size is unknown).
  double BodyScale() const;
  // Extra factor on the wrists' distance from the shoulders, so the user's span meets SMPL's
  // after the body scale (1 when the span is unknown).
  double ArmFactor() const;

  // Device poses -> joint poses at the user's size (lost trackers pass through unchanged).
  TrackerFrame DevicesToJoints(const TrackerFrame& device_poses) const;
  // Its inverse: the device poses that give these joint poses (what a headset and controllers
  // worn on a recorded body would report: `avatarposer trackers --devices`, the WebXR test).
  TrackerFrame JointsToDevices(const TrackerFrame& joint_poses) const;
  // Joint poses at the user's size -> SMPL size: positions relative to the floor point scaled
  // by 1 / BodyScale(), then each wrist's offset from the estimated shoulder centre (below and
  // behind the head, turned with the head's yaw) scaled by ArmFactor().
  TrackerFrame JointsToModel(const TrackerFrame& joints) const;
  // Both: what serve feeds the engine.
  TrackerFrame Apply(const TrackerFrame& device_poses) const {
    return JointsToModel(DevicesToJoints(device_poses));
  }
  // A body of SMPL size back to the user's: every position (and the root translation) scaled by
  // BodyScale() about the floor point; rotations unchanged. The arms are not un-stretched: the
  // output is an SMPL-proportioned body of the user's height.
  BodyPose ToUser(const BodyPose& model) const;
};

// Sets cal->user from a few frames of device poses captured while the user stands in a T-pose
// (arms straight out to the sides): mean head-joint height above the floor and mean
// wrist-to-wrist distance, after the device offsets. Frames with a lost head or wrist are
// skipped; throws ap::Error when none is usable or the result is implausible.
void CalibrateFromTPose(const std::vector<TrackerFrame>& device_frames, Calibration* cal);

// Sets cal->devices[i].rotation (head, left and right wrist) from the same T-pose capture,
// stood with the palms down: SMPL's rest pose, so each of these joints' rotation is then the
// body's yaw alone (identity wrists and head for a body facing +Z), the yaw taken from the
// right-to-left wrist line. Measures how the user holds the controllers and wears the headset
// instead of assuming the default hold. Same frame rules and errors as CalibrateFromTPose.
void CalibrateOrientationsFromTPose(const std::vector<TrackerFrame>& device_frames,
                                    Calibration* cal);

// Sets cal->devices[3] (the pelvis tracker: a Vive or SlimeVR tracker worn at the hips, strapped
// on at any angle) from the same T-pose capture, after the head's offsets and the user's size are
// known: its rotation so that the pelvis joint's is the body's yaw, and its offset to where the
// pelvis joint is, below the head joint as in SMPL's rest pose at the user's size. Frames
// without all four devices tracked are skipped; throws ap::Error when none is left or the
// tracker is implausibly far (0.5 m) from the pelvis. On failure *cal is left as it was.
void CalibratePelvisFromTPose(const std::vector<TrackerFrame>& device_frames, Calibration* cal);

// The T-pose measurements, as the pose engine's capture runs them: the device rotations
// (CalibrateOrientationsFromTPose), then the size through them (CalibrateFromTPose), then, with
// four trackers, the pelvis tracker (CalibratePelvisFromTPose). On failure (ap::Error) *cal is
// left as it was.
void CalibrateFromTPoseCapture(const std::vector<TrackerFrame>& device_frames, Calibration* cal,
                               int num_trackers = 3);

// Reads a calibration JSON file (configs/calibration.json documents every key); keys it does
// not know (other than "_comment"-style keys starting with '_') are errors.
Calibration LoadCalibration(const std::string& path);
Calibration ParseCalibration(const std::string& json_text, const std::string& where);

}  // namespace ap
