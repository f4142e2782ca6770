// A synthetic WindowSource for tests, benchmarks and smoke runs of the trainer: smooth random
// motion on SMPL-22 (sums of sinusoids as local rotations, a turning and walking root), with
// tracker features in the avatarposer-facts.md layout computed by FK. Torch-free.
#pragma once

#include <cstdint>
#include <vector>

#include "core/rotation.h"
#include "offline/window_source.h"

namespace ap {

// Tracker features of one frame (avatarposer-facts.md): 6D global rotations, 6D rotation
// velocities R_{t-1}^T R_t, positions, velocities p_t - p_{t-1}, each block over all trackers.
// rot/pos: global rotations and positions of the trackers at t-1 and t. out: 18 * n_trackers.
void TrackerFeatures(const Mat3* rot_prev, const Mat3* rot, const Vec3* pos_prev, const Vec3* pos,
                     int n_trackers, float* out);

class SyntheticWindowSource : public WindowSource {
 public:
  // `pelvis`: add the pelvis as a fourth tracker (72 features).
  SyntheticWindowSource(int sequences, int frames, std::uint64_t seed, bool pelvis = false);
  int feature_dim() const override { return feature_dim_; }
  void Sample(std::uint64_t first, int batch, int window, float* features, float* targets,
              float* contacts = nullptr) override;

 private:
  int feature_dim_ = 54, frames_ = 0;
  // Per sequence, [frame][dim]; contacts [frame][2] (FootStands of the motion's feet).
  std::vector<std::vector<float>> features_, targets_, contacts_;
  std::uint64_t seed_ = 0;
};

}  // namespace ap
