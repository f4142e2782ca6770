// Window re-synthesis (speed, body proportions) and device perturbations; see augment.h.
#include "offline/augment.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"
#include "offline/dataset.h"
#include "runtime/calibration.h"

namespace ap {

namespace {
bool IsArmBone(int j) {
  return j == smpl::kLeftElbow || j == smpl::kRightElbow || j == smpl::kLeftWrist ||
         j == smpl::kRightWrist;
}
bool IsLowerBody(int j) {
  using namespace smpl;
  return j == kPelvis || j == kLeftHip || j == kRightHip || j == kLeftKnee || j == kRightKnee ||
         j == kLeftAnkle || j == kRightAnkle || j == kLeftFoot || j == kRightFoot;
}
}  // namespace

Skeleton ScaledSmpl22(const BodyProportions& p) {
  Skeleton s = Smpl22();
  for (int j = 0; j < s.size(); ++j)
    s.offsets[j] *= p.stature * (IsArmBone(j) ? p.arms : 1.0) * (IsLowerBody(j) ? p.legs : 1.0);
  return s;
}

double StatureFactor(double stature_m) {
  return UserSizeFromStature(stature_m, 0).head_height / Smpl22Size().head_height;
}

void SynthesizeWindow(const SequenceView& s, double t0, double speed, const BodyProportions& body,
                      int n, std::size_t frames, TrackerPose* poses, float* targets) {
  const double last = t0 + (static_cast<double>(frames) - 1) * speed;
  // The same rounding tolerance at both ends: the sampler's fastest fitting speed puts them on
  // the sequence's first and last frames to within it.
  if (!(speed > 0) || t0 - speed < -1e-6 || last > static_cast<double>(s.frames) - 1 + 1e-6)
    throw Error("SynthesizeWindow: sequence '" + s.name + "' has " + std::to_string(s.frames) +
                " frames, the window needs times " + std::to_string(t0 - speed) + " to " +
                std::to_string(last));
  const Skeleton skel = ScaledSmpl22(body);
  const double pelvis_scale = body.stature * body.legs;
  const std::vector<int>& joints = TrackerJoints(n);
  std::vector<Mat3> local(22), global(22);
  std::vector<Vec3> position(22);
  for (std::size_t f = 0; f <= frames; ++f) {
    const double t = std::max(0.0, t0 + (static_cast<double>(f) - 1) * speed);
    const std::size_t a = std::min(static_cast<std::size_t>(t), s.frames - 1);
    const std::size_t b = std::min(a + 1, s.frames - 1);
    const double w = t - static_cast<double>(a);
    for (int j = 0; j < 22; ++j) {
      const float* pa = s.local_aa + a * 66 + 3 * j;
      const float* pb = s.local_aa + b * 66 + 3 * j;
      const Quat qa = AxisAngleToQuaternion(Vec3(pa[0], pa[1], pa[2]));
      const Quat qb = AxisAngleToQuaternion(Vec3(pb[0], pb[1], pb[2]));
      local[j] = w == 0 ? QuaternionToMatrix(qa) : QuaternionToMatrix(Slerp(qa, qb, w));
    }
    Vec3 root;
    for (int k = 0; k < 3; ++k) root[k] = (1 - w) * s.root[a * 3 + k] + w * s.root[b * 3 + k];
    const Vec3 translation = pelvis_scale * root - skel.offsets[0];
    ForwardKinematics(skel, local.data(), &translation, 1, global.data(), position.data());
    for (int i = 0; i < n; ++i) {
      poses[f * n + i].rotation = global[joints[i]];
      poses[f * n + i].position = position[joints[i]];
    }
    if (f > 0) PoseTargets(local.data(), targets + (f - 1) * kTargetDim);
  }
}

void PosesFromFeatures(const SequenceView& s, int n, std::size_t start, std::size_t frames,
                       TrackerPose* poses) {
  if (start + frames > s.frames)
    throw Error("PosesFromFeatures: frames " + std::to_string(start) + ".." +
                std::to_string(start + frames) + " lie outside sequence '" + s.name + "'");
  const int D = FeatureDim(n);
  for (std::size_t f = 0; f <= frames; ++f) {
    const std::size_t row = f == 0 ? (start == 0 ? 0 : start - 1) : start + f - 1;
    const float* x = s.features + row * D;
    for (int i = 0; i < n; ++i) {
      Vec6 d;
      for (int k = 0; k < 6; ++k) d[k] = x[6 * i + k];
      poses[f * n + i].rotation = SixDToMatrix(d);
      const float* p = x + 12 * n + 3 * i;
      poses[f * n + i].position = Vec3(p[0], p[1], p[2]);
    }
  }
}

void FeaturesFromPoses(const TrackerPose* poses, std::size_t frames, int n, float* features) {
  for (std::size_t f = 0; f < frames; ++f)
    TrackerFeatures(poses + (f + 1) * n, poses + f * n, n, features + f * FeatureDim(n));
}

namespace {
Vec3 RandomDirection(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Vec3 v(g(rng), g(rng), g(rng));
  const double len = v.norm();
  return len > 1e-12 ? Vec3(v / len) : Vec3(1, 0, 0);
}
}  // namespace

void PerturbTrackers(const DeviceNoise& d, std::size_t frames, int n, std::mt19937_64& rng,
                     TrackerPose* poses) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const std::size_t rows = frames + 1;
  for (int i = 0; i < n; ++i) {
    // Held offset: the device sits off the joint by a constant rigid transform.
    const Mat3 turn =
        AxisAngleToMatrix(Vec3(RandomDirection(rng) * Deg2Rad(d.max_offset_deg) * unit(rng)));
    const Vec3 shift = RandomDirection(rng) * d.max_offset_m * unit(rng);
    for (std::size_t f = 0; f < rows; ++f) {
      TrackerPose& p = poses[f * n + i];
      p.position += p.rotation * shift;
      p.rotation = p.rotation * turn;
    }
    // Noise, independent per frame.
    if (d.noise_m > 0 || d.noise_deg > 0) {
      const double sd_rad = Deg2Rad(d.noise_deg);
      for (std::size_t f = 0; f < rows; ++f) {
        TrackerPose& p = poses[f * n + i];
        p.position += d.noise_m * Vec3(gauss(rng), gauss(rng), gauss(rng));
        p.rotation =
            p.rotation * AxisAngleToMatrix(Vec3(sd_rad * Vec3(gauss(rng), gauss(rng), gauss(rng))));
      }
    }
    // Dropout: frames [first, first + length) hold the pose of frame first - 1.
    if (d.dropout > 0 && d.max_dropout_frames > 0 && unit(rng) < d.dropout) {
      const auto first = std::uniform_int_distribution<std::size_t>(1, frames)(rng);
      const auto length = std::uniform_int_distribution<std::size_t>(
          1, static_cast<std::size_t>(d.max_dropout_frames))(rng);
      for (std::size_t f = first; f < std::min(rows, first + length); ++f)
        poses[f * n + i] = poses[(first - 1) * n + i];
    }
  }
}

}  // namespace ap
