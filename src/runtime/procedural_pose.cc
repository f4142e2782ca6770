// The IK-only baseline's pose model; see procedural_pose.h.
#include "runtime/procedural_pose.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/features.h"

namespace ap {

namespace {

constexpr int kChain[5] = {smpl::kSpine1, smpl::kSpine2, smpl::kSpine3, smpl::kNeck, smpl::kHead};

// Head height above the floor of a pose (pelvis anywhere): the lower foot joint stands at
// foot_height.
double StandingHeadHeight(const std::array<Mat3, 22>& local, double foot_height) {
  std::array<Vec3, 22> p;
  const Vec3 zero = Vec3::Zero();
  ForwardKinematics(Smpl22(), local.data(), &zero, 1, nullptr, p.data());
  return p[smpl::kHead].y() - std::min(p[smpl::kLeftFoot].y(), p[smpl::kRightFoot].y()) +
         foot_height;
}

// Both legs bent by `knee` radians: the thighs swing forward by half of it and the ankles turn
// back by half, so the shins lean back and the feet stay flat.
void BendLegs(double knee, std::array<Mat3, 22>* local) {
  const Mat3 hip = AxisRotation(0, -0.5 * knee), k = AxisRotation(0, knee);
  for (int j : {smpl::kLeftHip, smpl::kRightHip, smpl::kLeftAnkle, smpl::kRightAnkle})
    (*local)[j] = hip;
  (*local)[smpl::kLeftKnee] = (*local)[smpl::kRightKnee] = k;
}

}  // namespace

ProceduralPoseModel::ProceduralPoseModel(const ProceduralPoseOptions& options) : options_(options) {
  if (!(options_.fps > 0)) throw Error("ProceduralPoseModel: fps must be positive");
  if (!(options_.yaw_time_constant_s > 0))
    throw Error("ProceduralPoseModel: yaw_time_constant_s must be positive");
  double sum = 0;
  for (double s : options_.chain_shares) sum += s;
  if (!(std::abs(sum - 1) < 1e-9))
    throw Error("ProceduralPoseModel: the chain shares sum to " + std::to_string(sum) + ", not 1");
  if (!(options_.max_knee_bend >= 0 && options_.max_knee_bend < kPi))
    throw Error("ProceduralPoseModel: max_knee_bend must be in [0, pi)");
}

void ProceduralPoseModel::Push(const float* features, float* out132) {
  Vec6 d;
  for (int k = 0; k < 6; ++k) d[k] = features[k];
  const Mat3 head = SixDToMatrix(d);
  const double head_y = features[12 * 3 + 1];
  const double heading = HeadingAngle(head);
  if (!started_) {
    yaw_ = heading;
    started_ = true;
  } else {
    const double a = 1 - std::exp(-1 / (options_.fps * options_.yaw_time_constant_s));
    yaw_ = std::remainder(yaw_ + a * std::remainder(heading - yaw_, 2 * kPi), 2 * kPi);
  }
  std::array<Mat3, 22> local;
  local.fill(Mat3::Identity());
  local[smpl::kPelvis] = AxisRotation(1, yaw_);
  // The head's rotation relative to the pelvis, shared along the chain about one axis: the
  // product of the chain's rotations is exactly that rotation.
  const Vec3 rel = MatrixToAxisAngle(Mat3(local[smpl::kPelvis].transpose() * head));
  for (int i = 0; i < 5; ++i)
    local[kChain[i]] = AxisAngleToMatrix(Vec3(options_.chain_shares[i] * rel));
  // Arms down (the left arm points along +X in the T-pose, the right along -X), elbows forward.
  local[smpl::kLeftShoulder] = AxisRotation(2, -options_.arm_down);
  local[smpl::kRightShoulder] = AxisRotation(2, options_.arm_down);
  local[smpl::kLeftElbow] = AxisRotation(1, -options_.elbow_bend);
  local[smpl::kRightElbow] = AxisRotation(1, options_.elbow_bend);
  if (options_.bend_knees && head_y < StandingHeadHeight(local, options_.foot_height)) {
    // The head height falls as the knees bend: bisect for the bend that meets the tracker.
    double lo = 0, hi = options_.max_knee_bend;
    BendLegs(hi, &local);
    if (StandingHeadHeight(local, options_.foot_height) < head_y) {
      for (int it = 0; it < 30; ++it) {
        const double mid = 0.5 * (lo + hi);
        BendLegs(mid, &local);
        (StandingHeadHeight(local, options_.foot_height) > head_y ? lo : hi) = mid;
      }
      BendLegs(0.5 * (lo + hi), &local);
    }
  }
  PoseTargets(local.data(), out132);
}

std::unique_ptr<PoseEngine> MakeProceduralEngine(const EngineOptions& engine,
                                                 const ProceduralPoseOptions& options) {
  ProceduralPoseOptions o = options;
  o.fps = engine.model_fps;
  return std::make_unique<PoseEngine>(std::make_unique<ProceduralPoseModel>(o), engine);
}

}  // namespace ap
