// A motion: a skeleton and, per frame, every joint's local rotation and local translation.
// BVH files, AMASS sequences and the retargeted SMPL-22 takes all become this.
#pragma once

#include <cstddef>
#include <vector>

#include "core/skeleton.h"

namespace ap {

struct Motion {
  Skeleton skeleton;
  double fps = 0.0;
  std::size_t num_frames = 0;
  // [frame * J + joint]: local rotation, and translation relative to the parent in the
  // parent's frame (the skeleton offset unless a position channel animates it; the root's is
  // its position in the world).
  std::vector<Mat3> rotations;
  std::vector<Vec3> translations;

  int num_joints() const { return skeleton.size(); }
  double duration() const { return fps > 0 ? static_cast<double>(num_frames) / fps : 0.0; }
  // Global rotations and positions of every joint, [frame * J + joint].
  void GlobalPose(std::vector<Mat3>* global_rot, std::vector<Vec3>* global_pos) const;
};

}  // namespace ap

namespace ap {

// Resamples to `fps` (> 0): frame k sits at time k / fps, from 0 up to the last source frame;
// rotations are slerped and translations interpolated linearly between the two nearest source
// frames. A motion with one frame, or already at `fps`, is returned unchanged.
Motion Resample(const Motion& motion, double fps);

}  // namespace ap
