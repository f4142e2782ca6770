// Skeletons and forward kinematics: joint names, parents and rest offsets; local rotations to
// global rotations and positions (batched over frames) and back. SMPL-22, the canonical
// skeleton of the project (shared/reference/smpl22.md), is built in.
#pragma once

#include <string>
#include <vector>

#include "core/rotation.h"

namespace ap {

struct Skeleton {
  std::vector<std::string> names;
  std::vector<int> parents;  // parents[0] == -1; parents[j] < j for every other joint
  // offsets[j]: rest position of j relative to its parent, in the parent's frame (rest frames
  // are identity, as in SMPL). offsets[0] is the root's rest position.
  std::vector<Vec3> offsets;

  int size() const { return static_cast<int>(names.size()); }
  // Index of the joint with this name, or -1.
  int Find(const std::string& name) const;
  // Empty when the skeleton is well formed, else what is wrong.
  std::string Validate() const;
  // Absolute rest joint positions (FK of the identity pose).
  std::vector<Vec3> RestPositions() const;
  // A "reference" root: joint 0 with exactly one child, as game rigs put a root on the floor
  // (Bandai Namco's joint_Root) under the hips. Its bone says nothing about the body.
  bool HasReferenceRoot() const;
  // Builds a skeleton from absolute rest joint positions (offsets = child - parent).
  static Skeleton FromRestPositions(std::vector<std::string> names, std::vector<int> parents,
                                    const std::vector<Vec3>& rest_positions);
};

// SMPL-22 joint indices (smpl22.md).
namespace smpl {
enum Joint : int {
  kPelvis = 0,
  kLeftHip,
  kRightHip,
  kSpine1,
  kLeftKnee,
  kRightKnee,
  kSpine2,
  kLeftAnkle,
  kRightAnkle,
  kSpine3,
  kLeftFoot,
  kRightFoot,
  kNeck,
  kLeftCollar,
  kRightCollar,
  kHead,
  kLeftShoulder,
  kRightShoulder,
  kLeftElbow,
  kRightElbow,
  kLeftWrist,
  kRightWrist,
};
constexpr int kNumJoints = 22;
}  // namespace smpl

// Height of SMPL's foot joint (the ball of the foot) above the floor when the sole is down:
// 4.5 cm, what the Bandai Namco toe joints show at contact after scaling to SMPL's size. The
// retargeter puts the floor there; the floor IK keeps the feet at or above it.
constexpr double kSmplFootContact = 0.045;

// The neutral SMPL model's 22 body joints at zero shape, metres, +Y up, facing +Z.
const Skeleton& Smpl22();

// FK over `frames` frames of J = skel.size() joints, arrays indexed [frame * J + joint].
// The root is placed at root_translation[f] + offsets[0] (the SMPL / AMASS convention).
// global_rot or global_pos may be null when not wanted.
void ForwardKinematics(const Skeleton& skel, const Mat3* local_rot, const Vec3* root_translation,
                       std::size_t frames, Mat3* global_rot, Vec3* global_pos);

// FK where every joint has its own per-frame translation relative to its parent
// (local_trans[f * J + j]; the root's is its position), as BVH position channels give.
void ForwardKinematicsWithTranslations(const Skeleton& skel, const Mat3* local_rot,
                                       const Vec3* local_trans, std::size_t frames,
                                       Mat3* global_rot, Vec3* global_pos);

// Inverse of FK's rotation part: local[j] = global[parent]^T global[j].
void GlobalToLocal(const Skeleton& skel, const Mat3* global_rot, std::size_t frames,
                   Mat3* local_rot);

}  // namespace ap
