// Tracker features and pose targets; see features.h.
#include "runtime/features.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/skeleton.h"

namespace ap {

namespace {
void Store6D(const Mat3& R, float* out) {
  for (int c = 0; c < 2; ++c)
    for (int r = 0; r < 3; ++r) out[3 * c + r] = static_cast<float>(R(r, c));
}
Mat3 Load6D(const float* in) {
  return SixDToMatrix(Vec6(Eigen::Map<const Eigen::Matrix<float, 6, 1>>(in).cast<double>()));
}
void Store3(const Vec3& v, float* out) {
  for (int r = 0; r < 3; ++r) out[r] = static_cast<float>(v[r]);
}
}  // namespace

int FeatureColumnWithMoreTrackers(int k, int n, int m) {
  if (n < 1 || m < n || k < 0 || k >= FeatureDim(n))
    throw Error("FeatureColumnWithMoreTrackers: column " + std::to_string(k) + " of " +
                std::to_string(n) + " trackers into " + std::to_string(m));
  // Blocks of per-tracker widths 6 (rotation), 6 (rotation velocity), 3 (position), 3 (velocity).
  constexpr int widths[4] = {6, 6, 3, 3};
  int from = 0, to = 0;
  for (int w : widths) {
    if (k < from + w * n) return to + (k - from);
    from += w * n;
    to += w * m;
  }
  return -1;  // unreachable: k < FeatureDim(n)
}

void TrackerFeatures(const TrackerPose* cur, const TrackerPose* prev, int n, float* out) {
  for (int i = 0; i < n; ++i) {
    Store6D(cur[i].rotation, out + 6 * i);
    Store6D(prev[i].rotation.transpose() * cur[i].rotation, out + 6 * n + 6 * i);
    Store3(cur[i].position, out + 12 * n + 3 * i);
    Store3(cur[i].position - prev[i].position, out + 15 * n + 3 * i);
  }
}

void SequenceFeatures(const Mat3* global_rot, const Vec3* global_pos, std::size_t frames, int J,
                      int n, float* out) {
  const std::vector<int>& joints = TrackerJoints(n);
  std::vector<TrackerPose> cur(n), prev(n);
  for (std::size_t f = 0; f < frames; ++f) {
    for (int i = 0; i < n; ++i) {
      cur[i].rotation = global_rot[f * J + joints[i]];
      cur[i].position = global_pos[f * J + joints[i]];
    }
    TrackerFeatures(cur.data(), f == 0 ? cur.data() : prev.data(), n, out + f * FeatureDim(n));
    std::swap(cur, prev);
  }
}

namespace {
void RotateVec(const Mat3& rot, float* v, const Vec3& shift = Vec3::Zero()) {
  const Vec3 x(v[0], v[1], v[2]);
  Store3(rot * x + shift, v);
}
}  // namespace

void TransformFeatures(float* features, std::size_t frames, int n, const Mat3& rot,
                       const Vec3& shift) {
  const int D = FeatureDim(n);
  for (std::size_t f = 0; f < frames; ++f) {
    float* x = features + f * D;
    for (int i = 0; i < n; ++i) {
      RotateVec(rot, x + 6 * i);
      RotateVec(rot, x + 6 * i + 3);
      RotateVec(rot, x + 12 * n + 3 * i, shift);
      RotateVec(rot, x + 15 * n + 3 * i);
    }
  }
}

void TransformTargets(float* targets, std::size_t frames, const Mat3& rot) {
  for (std::size_t f = 0; f < frames; ++f) {
    RotateVec(rot, targets + f * kTargetDim);
    RotateVec(rot, targets + f * kTargetDim + 3);
  }
}

namespace {
// Signs of a 6D rotation's entries (R(r, c) at 3c + r) under R -> M R M, M = diag(-1, 1, 1).
constexpr float kMirror6D[6] = {1, -1, -1, -1, 1, 1};
void Mirror6D(float* v) {
  for (int i = 0; i < 6; ++i) v[i] *= kMirror6D[i];
}
}  // namespace

int MirrorJoint(int k) {
  static constexpr int kTwin[22] = {0,  2,  1,  3,  5,  4,  6,  8,  7,  9,  11,
                                    10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20};
  return kTwin[k];
}

void MirrorFeatures(float* features, std::size_t frames, int n) {
  const int D = FeatureDim(n);
  const std::vector<int>& joints = TrackerJoints(n);
  std::vector<int> twin(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i)
    twin[static_cast<std::size_t>(i)] = static_cast<int>(
        std::find(joints.begin(), joints.end(), MirrorJoint(joints[static_cast<std::size_t>(i)])) -
        joints.begin());
  std::vector<float> x(static_cast<std::size_t>(D));
  for (std::size_t f = 0; f < frames; ++f) {
    float* out = features + f * D;
    std::copy_n(out, D, x.data());
    for (int i = 0; i < n; ++i) {
      const int t = twin[static_cast<std::size_t>(i)];
      for (int block : {0, 6 * n}) {  // rotation, rotation velocity
        std::copy_n(x.data() + block + 6 * t, 6, out + block + 6 * i);
        Mirror6D(out + block + 6 * i);
      }
      for (int block : {12 * n, 15 * n}) {  // position, velocity
        std::copy_n(x.data() + block + 3 * t, 3, out + block + 3 * i);
        out[block + 3 * i] = -out[block + 3 * i];
      }
    }
  }
}

void MirrorTargets(float* targets, std::size_t frames) {
  float y[kTargetDim];
  for (std::size_t f = 0; f < frames; ++f) {
    float* out = targets + f * kTargetDim;
    std::copy_n(out, kTargetDim, y);
    for (int k = 0; k < 22; ++k) {
      std::copy_n(y + 6 * MirrorJoint(k), 6, out + 6 * k);
      Mirror6D(out + 6 * k);
    }
  }
}

bool IsLeafTracker(int joint) {
  return joint == smpl::kHead || joint == smpl::kLeftWrist || joint == smpl::kRightWrist;
}

Mat3 LeafTwist(int joint, double angle) {
  if (!IsLeafTracker(joint))
    throw Error("LeafTwist: SMPL joint " + std::to_string(joint) +
                " is not a leaf joint and cannot be twisted");
  const Vec3 axis = Smpl22().offsets[static_cast<std::size_t>(joint)].normalized();
  return AxisAngleToMatrix(Vec3(angle * axis));
}

void TwistLeafTrackers(float* features, float* targets, std::size_t frames, int n,
                       const double* angles, const double* rates) {
  const std::vector<int>& joints = TrackerJoints(n);
  const int D = FeatureDim(n);
  const double centre = 0.5 * (static_cast<double>(frames) - 1);
  for (int i = 0; i < n; ++i) {
    const double rate = rates ? rates[i] : 0.0;
    if (angles[i] == 0 && rate == 0) continue;
    const int j = joints[static_cast<std::size_t>(i)];
    auto twist = [&](double f) { return LeafTwist(j, angles[i] + rate * (f - centre)); };
    Mat3 prev = twist(-1);
    for (std::size_t f = 0; f < frames; ++f) {
      const Mat3 R = rate == 0 ? prev : twist(static_cast<double>(f));
      float* x = features + f * D;
      Store6D(Load6D(x + 6 * i) * R, x + 6 * i);
      // Rotation velocity: (G_{t-1} R_{t-1})^T (G_t R_t) = R_{t-1}^T V R_t.
      Store6D(prev.transpose() * Load6D(x + 6 * n + 6 * i) * R, x + 6 * n + 6 * i);
      float* y = targets + f * kTargetDim + 6 * j;
      Store6D(Load6D(y) * R, y);
      prev = R;
    }
  }
}

double HeadingAngle(const Mat3& rotation) {
  Vec3 forward = rotation.col(2);
  if (forward.x() * forward.x() + forward.z() * forward.z() < 1e-6)
    forward = forward.y() < 0 ? Vec3(rotation.col(1)) : Vec3(-rotation.col(1));
  return std::atan2(forward.x(), forward.z());
}

void PoseTargets(const Mat3* local_rot, float* out) {
  for (int j = 0; j < 22; ++j) Store6D(local_rot[j], out + 6 * j);
}

void TargetsToLocalRotations(const float* targets, Mat3* local_rot) {
  for (int j = 0; j < 22; ++j) local_rot[j] = Load6D(targets + 6 * j);
}

}  // namespace ap
