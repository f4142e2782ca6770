// Tracker features and pose targets: the one implementation used by dataset preparation,
// training windows and the runtime, so training and inference cannot drift.
// Layout (avatarposer-facts.md), concatenated over trackers, not interleaved per tracker:
//   [6D global rotation x n][6D rotation velocity R_{t-1}^T R_t x n][position x n][p_t - p_{t-1} x
//   n]
// Targets: 6D pelvis global orientation, then 6D local rotations of SMPL joints 1..21 (132).
#pragma once

#include <cstddef>
#include <vector>

#include "core/rotation.h"

namespace ap {

// Tracked SMPL joints: head, left wrist, right wrist; the four-input variant adds the pelvis.
inline const std::vector<int>& TrackerJoints(int num_trackers) {
  static const std::vector<int> three = {15, 20, 21}, four = {15, 20, 21, 0};
  return num_trackers == 4 ? four : three;
}
constexpr int FeatureDim(int num_trackers) { return 18 * num_trackers; }
// Where feature column k of the n-tracker layout lies in the layout of m >= n trackers (the
// first n trackers keep their order; the extra ones' columns are the ones no k maps to). Used to
// start a four-input network from a three-input one.
int FeatureColumnWithMoreTrackers(int k, int n, int m);
constexpr int kTargetDim = 132;

struct TrackerPose {
  Mat3 rotation = Mat3::Identity();  // world orientation of the tracked joint
  Vec3 position = Vec3::Zero();      // world position, metres
};

// Features of one frame from this frame's and the previous frame's tracker poses
// (pass the same poses twice for the first frame: zero velocities). `out` has FeatureDim(n).
void TrackerFeatures(const TrackerPose* current, const TrackerPose* previous, int num_trackers,
                     float* out);

// Features of a whole sequence from FK results [frame * J + joint]; `out` is frames x dim.
void SequenceFeatures(const Mat3* global_rot, const Vec3* global_pos, std::size_t frames, int J,
                      int num_trackers, float* out);

// Applies a world transform x -> rot * x + shift to features in place (frames x dim):
// rotations and positions rotate, positions shift, velocities rotate, rotation velocities
// (R_{t-1}^T R_t) are unchanged. Used for the random yaw / translation augmentation.
void TransformFeatures(float* features, std::size_t frames, int num_trackers, const Mat3& rot,
                       const Vec3& shift);
// The same world rotation applied to targets in place (frames x 132): only the pelvis global
// orientation (the first 6 values) changes.
void TransformTargets(float* targets, std::size_t frames, const Mat3& rot);

// The mirror image of a motion (x -> -x, SMPL's left and right exchanged) applied in place to
// features (frames x dim) and targets (frames x 132): every rotation R becomes M R M with
// M = diag(-1, 1, 1), positions and velocities have x negated, and the left and right trackers
// and joints trade places (MirrorJoint). Exact for what was computed from world poses; SMPL's
// rest skeleton is symmetric to within 2 mm, so FK of mirrored targets is the mirrored body to
// that precision. Used for the mirroring augmentation (left-handed users, one-sided takes).
void MirrorFeatures(float* features, std::size_t frames, int num_trackers);
void MirrorTargets(float* targets, std::size_t frames);
// SMPL-22 joint k's mirror twin (left_hip <-> right_hip, ...; the spine, neck and head stay).
int MirrorJoint(int k);

// Twists the leaf tracked joints (head, wrists: no SMPL-22 joint hangs below them) about the
// rest direction of the bone into them: tracker i at frame f by the angle
// a_f = angles[i] + rates[i] * (f - (frames - 1) / 2) radians (rates per frame; null: constant).
// The joint's local rotation L_f becomes L_f R_f and its tracker's world rotation G_f becomes
// G_f R_f, with R_f = AxisAngle(axis, a_f); the rotation velocity feature G_{f-1}^T G_f becomes
// R_{f-1}^T G_{f-1}^T G_f R_f (frame 0's previous frame twisted by a_{-1}); positions do not
// change. Applied in place to features (frames x dim) and targets (frames x 132), exactly as if
// the motion had been twisted before its features were made. The pelvis tracker of the
// four-input variant is not a leaf: its angle and rate must be 0. Used for the twist
// augmentation (a controller rolls about the forearm, a head turns on its neck, more freely
// and faster than in the training takes).
void TwistLeafTrackers(float* features, float* targets, std::size_t frames, int num_trackers,
                       const double* angles, const double* rates = nullptr);
// Whether TwistLeafTrackers can twist this tracked SMPL joint: the head and the wrists.
bool IsLeafTracker(int joint);
// The R of TwistLeafTrackers for SMPL joint `joint` (IsLeafTracker; others throw ap::Error).
Mat3 LeafTwist(int joint, double angle);

// The heading of a world orientation (a tracker's, a joint's): its angle about +Y, from its
// forward axis (+Z; SMPL faces +Z) projected on the floor, or, where that axis is vertical
// (looking straight down or up), from its up axis, which then points forward or backward.
double HeadingAngle(const Mat3& rotation);

// Targets of one frame from the 22 local rotations (local[0] is the pelvis global orientation).
void PoseTargets(const Mat3* local_rot, float* out);
// Back from targets to 22 local rotation matrices (Gram-Schmidt).
void TargetsToLocalRotations(const float* targets, Mat3* local_rot);

}  // namespace ap
