// The evaluation metrics of ../shared/data/PROTOCOLS.md (AGRoL's and AvatarPoser's code):
// MPJPE, MPJRE (per-component and geodesic), MPJVE, Jitter, H-PE, U-PE, L-PE, Root-PE and foot
// skating, per sequence, and their average over sequences.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/rotation.h"

namespace ap {

struct SequenceMetrics {
  std::string name;
  std::size_t frames = 0;
  double mpjre_deg = 0, mpjre_geodesic_deg = 0, mpjpe_cm = 0, mpjve_cms = 0;
  double jitter = 0, jitter_gt = 0;  // 10^2 m/s^3
  double hpe_cm = 0, upe_cm = 0, lpe_cm = 0, rootpe_cm = 0;
  double foot_skate_cms = 0;
};

// One sequence of F frames: positions [F * 22] (metres), local rotations as axis-angle
// [F * 22] (joint 0 is the root and is excluded from MPJRE), at `fps`.
SequenceMetrics ComputeMetrics(const std::string& name, const std::vector<Vec3>& pred_pos,
                               const std::vector<Vec3>& gt_pos, const std::vector<Vec3>& pred_aa,
                               const std::vector<Vec3>& gt_aa, double fps);

// Mean over sequences (each sequence counts once); `frames` is the total.
SequenceMetrics AverageMetrics(const std::vector<SequenceMetrics>& per_sequence);

}  // namespace ap
