// The IK-only baseline (the role of Final IK in the paper): a per-frame pose model with no
// learned weights, driven by the head tracker. The pelvis stays upright and turns to follow the
// head's heading (smoothly); the spine (joints 3, 6, 9), neck and head share the head's rotation
// relative to the pelvis, so the head joint's global orientation is the tracked one; the legs
// stand straight, and bend at hips, knees and ankles when the head is lower than standing height;
// the arms hang with the elbows bent a little, and the pose engine's arm IK then puts the wrists
// on the wrist trackers. docs/runtime.md and docs/baselines.md describe it.
#pragma once

#include <array>
#include <memory>

#include "runtime/pose_engine.h"

namespace ap {

struct ProceduralPoseOptions {
  double fps = 60.0;  // model rate (MakeProceduralEngine uses the engine's model_fps)
  double yaw_time_constant_s = 0.3;  // the pelvis heading follows the head's with this lag
  // Shares of the head's rotation relative to the pelvis taken by spine1, spine2, spine3, neck
  // and head (they must sum to 1 for the head's orientation to be met).
  std::array<double, 5> chain_shares = {0.1, 0.1, 0.15, 0.25, 0.4};
  double arm_down = 1.2;    // radians the shoulders lower the arms from SMPL's T-pose
  double elbow_bend = 0.4;  // radians, forward: the bend direction of the arm IK
  // Crouch when the head is lower than standing height. The floor is y = 0 and a standing
  // foot joint (10, 11) is foot_height above it (the prepared data's convention).
  bool bend_knees = true;
  double foot_height = 0.045;
  double max_knee_bend = 2.4;  // radians at the knees (hips and ankles take half each)
};

class ProceduralPoseModel : public FrameModel {
 public:
  // Throws ap::Error for options out of range (fps or time constant not positive, shares that
  // do not sum to 1, a negative knee limit).
  explicit ProceduralPoseModel(const ProceduralPoseOptions& options = {});
  int num_trackers() const override { return 3; }
  void Reset() override { started_ = false; }
  void Push(const float* features, float* out132) override;
  // The current pelvis heading (radians about +Y).
  double pelvis_yaw() const { return yaw_; }

 private:
  ProceduralPoseOptions options_;
  bool started_ = false;
  double yaw_ = 0;
};

std::unique_ptr<PoseEngine> MakeProceduralEngine(const EngineOptions& engine = {},
                                                 const ProceduralPoseOptions& options = {});

}  // namespace ap
