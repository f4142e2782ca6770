// The evaluation metrics of ../shared/data/PROTOCOLS.md (AGRoL's and AvatarPoser's code):
// MPJPE, MPJRE (per-component and geodesic), MPJVE, Jitter, H-PE, U-PE, L-PE, Root-PE, foot
// skating and floor penetration, per sequence, and their average over sequences; also each joint's
// position error and, for plots of error over time, one sequence's per-frame MPJPE and H-PE.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "core/motion.h"
#include "core/rotation.h"

namespace ap {

// A foot stands in a frame when its foot joint (10/11) moves less than 1 cm to the next frame at
// 60 Hz (kFootContactSpeed m/s): the rule of the foot-skating metric (PROTOCOLS.md), also the
// trainer's foot-contact labels (WindowSource contacts).
inline constexpr double kFootContactSpeed = 0.6;
inline bool FootStands(const Vec3& here, const Vec3& next, double fps) {
  return (next - here).norm() * fps < kFootContactSpeed;
}

struct SequenceMetrics {
  std::string name;
  std::size_t frames = 0;
  double mpjre_deg = 0, mpjre_geodesic_deg = 0, mpjpe_cm = 0, mpjve_cms = 0;
  double jitter = 0, jitter_gt = 0;  // 10^2 m/s^3
  double hpe_cm = 0, upe_cm = 0, lpe_cm = 0, rootpe_cm = 0;
  double foot_skate_cms = 0;
  // Floor penetration: the mean over frames of how far the lower foot joint (10/11, the ball of
  // the foot) is below its contact height kSmplFootContact above the floor y = 0, cm (0 in a
  // frame where it is not below); the same for the ground truth (whose floor the retargeting
  // placed at that height in its lowest 5% of frames).
  double floor_penetration_cm = 0, floor_penetration_gt_cm = 0;
  // Per joint (SMPL-22 order): the mean over frames of that joint's position error, cm. MPJPE
  // is their mean, H-PE, U-PE, L-PE and Root-PE the means over their joint groups.
  std::array<double, 22> joint_pe_cm{};
  // Per joint: the mean over frame pairs of that joint's velocity error, cm/s; MPJVE is their
  // mean.
  std::array<double, 22> joint_ve_cms{};
};

// One sequence of F frames: positions [F * 22] (metres), local rotations as axis-angle
// [F * 22] (joint 0 is the root and is excluded from MPJRE), at `fps`.
SequenceMetrics ComputeMetrics(const std::string& name, const std::vector<Vec3>& pred_pos,
                               const std::vector<Vec3>& gt_pos, const std::vector<Vec3>& pred_aa,
                               const std::vector<Vec3>& gt_aa, double fps);

// The metrics of a predicted SMPL-22 motion against a ground truth one (same joints, same frame
// rate), over the frames both have. Throws ap::Error when either is not 22 joints, the rates
// differ or there is no frame in common.
SequenceMetrics CompareMotions(const std::string& name, const Motion& pred, const Motion& gt);

// Mean over sequences (each sequence counts once); `frames` is the total.
SequenceMetrics AverageMetrics(const std::vector<SequenceMetrics>& per_sequence);

// Per-frame errors of one sequence (cm): MPJPE (mean over the 22 joints) and H-PE (mean over
// the two wrists) of each frame, for error-over-time plots.
struct ErrorTrace {
  std::string name;
  double fps = 0;
  std::vector<double> mpjpe_cm, hpe_cm;
};
ErrorTrace ComputeErrorTrace(const std::string& name, const std::vector<Vec3>& pred_pos,
                             const std::vector<Vec3>& gt_pos, double fps);

}  // namespace ap
