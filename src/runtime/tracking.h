// The pose engine's input and output, apart from the engine so that calibration and the file
// formats can use them: tracker samples and frames (in), body poses on SMPL-22 (out).
#pragma once

#include <array>

#include "core/rotation.h"

namespace ap {

struct TrackerSample {
  Vec3 position = Vec3::Zero();  // world, metres, +Y up
  Quat rotation = Quat::Identity();
  bool valid = true;  // false: the device lost tracking this frame
};

// Trackers in order: head, left wrist, right wrist (then pelvis for the four-input model).
struct TrackerFrame {
  double time = 0.0;  // seconds, increasing
  std::array<TrackerSample, 4> trackers;
};

struct BodyPose {
  double time = 0.0;
  std::array<Mat3, 22> local;            // local rotations (local[0]: pelvis global orientation)
  std::array<Mat3, 22> global;           // global rotations
  std::array<Vec3, 22> position;         // joint world positions
  Vec3 root_translation = Vec3::Zero();  // as ForwardKinematics takes it
  bool tracking = true;                  // false while any tracker is held (lost) or easing back
};

}  // namespace ap
