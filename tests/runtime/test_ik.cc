// Arm IK: the analytic solve hits reachable targets exactly and changes only the arm joints,
// reaches towards unreachable ones, keeps the elbow swivel and leaves exact input alone; Adam's
// Jacobian matches finite differences and its error falls; LM converges; Validate explains.
#include <gtest/gtest.h>

#include <functional>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/skeleton.h"
#include "runtime/ik.h"

namespace ap {
namespace {

constexpr int kJ = smpl::kNumJoints;

struct Fk22 {
  std::vector<Mat3> R = std::vector<Mat3>(kJ);
  std::vector<Vec3> p = std::vector<Vec3>(kJ);
};

Fk22 RunFk(const std::vector<Mat3>& L, const Vec3& root, const Skeleton& skel = Smpl22()) {
  Fk22 f;
  ForwardKinematics(skel, L.data(), &root, 1, f.R.data(), f.p.data());
  return f;
}

Vec3 RandomUnit(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Vec3 v(n(rng), n(rng), n(rng));
  return v.normalized();
}

// A random pose: every joint turned by up to ~0.3 rad, the arms lowered and the elbows bent by
// a random amount, like what a network predicts.
std::vector<Mat3> RandomPose(std::mt19937& rng, double sigma = 0.3) {
  std::normal_distribution<double> n(0, sigma);
  std::uniform_real_distribution<double> bend(0.2, 2.0), lower(0.3, 1.2);
  std::vector<Mat3> L(kJ);
  for (int j = 0; j < kJ; ++j) L[j] = AxisAngleToMatrix(Vec3(n(rng), n(rng), n(rng)));
  L[16] = AxisRotation(2, -lower(rng)) * L[16];
  L[17] = AxisRotation(2, lower(rng)) * L[17];
  L[18] = AxisRotation(1, -bend(rng)) * L[18];
  L[19] = AxisRotation(1, bend(rng)) * L[19];
  return L;
}

double Lengths(int side, const Skeleton& skel = Smpl22()) {
  const ArmJoints a = SmplArm(side);
  return skel.offsets[a.elbow].norm() + skel.offsets[a.wrist].norm();
}

bool IsArmJoint(int j) { return j >= 16 && j <= 19; }

double MaxDiff(const Mat3& a, const Mat3& b) { return (a - b).cwiseAbs().maxCoeff(); }

double BendAngle(const Fk22& f, int side) {
  const ArmJoints a = SmplArm(side);
  const Vec3 u = f.p[a.elbow] - f.p[a.shoulder], v = f.p[a.wrist] - f.p[a.elbow];
  return std::atan2(u.cross(v).norm(), u.dot(v));
}

ArmIkJob MakeJob(std::vector<Mat3>* L, const Vec3& root, const Vec3& left, const Vec3& right) {
  ArmIkJob job;
  job.skeleton = &Smpl22();
  job.local_rotations = L->data();
  job.root_translation = root;
  job.target_wrist[0] = left;
  job.target_wrist[1] = right;
  return job;
}

// Reachable target for one arm: a random direction from the shoulder at a random distance
// inside the reachable range.
Vec3 ReachableTarget(const Fk22& f, int side, std::mt19937& rng) {
  const Skeleton& s = Smpl22();
  const ArmJoints a = SmplArm(side);
  const double la = s.offsets[a.elbow].norm(), lb = s.offsets[a.wrist].norm();
  std::uniform_real_distribution<double> dist(std::abs(la - lb) + 0.05, 0.97 * (la + lb));
  return f.p[a.shoulder] + dist(rng) * RandomUnit(rng);
}

// Floor IK: a body sunk into the floor gets each foot lifted exactly onto its contact height
// (ankle or ball of foot, whichever was short), the feet keep their world orientation, the
// knees bend forward (about +X), only hips, knees and ankles change; a body above the floor,
// and a leg that is not below it, are left exactly as they were.
TEST(FloorIk, LiftsSunkFeetOntoTheFloorAndLeavesTheRestAlone) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Mat3> L = RandomPose(rng, 0.15);
    const Fk22 rest = RunFk(L, Vec3::Zero());
    const double lowest = std::min({rest.p[7].y(), rest.p[8].y(), rest.p[10].y(), rest.p[11].y()});
    // Sink the body so the lowest foot point is 6 cm through the floor, then lift the other
    // leg's foot clear of it.
    const double sink = -0.06 - lowest;
    std::vector<Mat3> original = L;
    FloorIkJob job;
    job.skeleton = &Smpl22();
    job.local_rotations = L.data();
    job.root_translation = Vec3(0.1, sink, -0.2);
    const Fk22 before = RunFk(L, job.root_translation);
    double lifted[2] = {0, 0};
    ASSERT_TRUE(job.Run(lifted));
    const Fk22 after = RunFk(L, job.root_translation);
    for (int side = 0; side < 2; ++side) {
      const int ankle = 7 + side, foot = 10 + side;
      const double need = std::max({0.0, job.min_ankle_height - before.p[ankle].y(),
                                    job.min_foot_height - before.p[foot].y()});
      EXPECT_NEAR(lifted[side], need, 1e-12);
      if (need > 0) {
        // Lifted straight up by the shortfall: at least one of the two is exactly on its height.
        EXPECT_LT((after.p[ankle] - (before.p[ankle] + Vec3(0, need, 0))).norm(), 1e-6)
            << "trial " << trial << " side " << side;
        EXPECT_GE(after.p[ankle].y(), job.min_ankle_height - 1e-6);
        EXPECT_GE(after.p[foot].y(), job.min_foot_height - 1e-6);
        EXPECT_LT(MaxDiff(after.R[ankle], before.R[ankle]), 1e-9);  // the foot keeps its angle
      } else {
        for (int j : {1 + side, 4 + side, 7 + side}) EXPECT_EQ(L[j], original[j]);
      }
    }
    for (int j = 0; j < kJ; ++j) {
      const bool leg = j == 1 || j == 2 || j == 4 || j == 5 || j == 7 || j == 8;
      if (!leg) {
        EXPECT_EQ(L[j], original[j]) << "joint " << j;
      }
    }
  }
  // Standing on the floor (lowest foot point above its height): nothing changes.
  std::vector<Mat3> L(kJ, Mat3::Identity());
  FloorIkJob job;
  job.skeleton = &Smpl22();
  job.local_rotations = L.data();
  job.root_translation = Vec3(0, 1.5, 0);
  double lifted[2] = {1, 1};
  ASSERT_TRUE(job.Run(lifted));
  EXPECT_EQ(lifted[0], 0.0);
  EXPECT_EQ(lifted[1], 0.0);
  for (const Mat3& R : L) EXPECT_EQ(R, Mat3::Identity());
  // Straight legs 10 cm through the floor: the knees bend forward to lift the feet.
  job.root_translation = Vec3(0, 1.143 + kSmplFootContact - 0.10, 0);
  ASSERT_TRUE(job.Run(lifted));
  EXPECT_GT(MatrixToAxisAngle(L[4]).x(), 0.1);
  EXPECT_GT(MatrixToAxisAngle(L[5]).x(), 0.1);
  std::string why;
  job.floor_y = std::nan("");
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("floor_y"), std::string::npos) << why;
}

// Spine IK: targets taken from another pose that differs in the pelvis and the spine (a tracked
// pelvis and head): the head lands exactly on its target, the head, thighs and upper arms keep
// their global orientations, the pelvis takes its target rotation and is off its target
// position only by the difference in spine1-to-head reach; only the pelvis, hips, spine, head
// and shoulders change. A pose that already meets its targets stays as it was.
TEST(SpineIk, PinsThePelvisAndBendsTheSpineOntoTheHead) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 0.25);
  double worst = 0;
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<Mat3> L = RandomPose(rng, 0.15);
    std::vector<Mat3> truth = L;
    for (int j : {0, 3, 6, 9}) truth[j] = AxisAngleToMatrix(Vec3(n(rng), n(rng), n(rng))) * L[j];
    const Vec3 root(n(rng), 0.9 + n(rng), n(rng));
    const Fk22 want = RunFk(truth, root);
    const Fk22 before = RunFk(L, Vec3(0.5, 0, 0.3));
    const std::vector<Mat3> original = L;
    SpineIkJob job;
    job.skeleton = &Smpl22();
    job.local_rotations = L.data();
    Vec3 placed = Vec3::Constant(std::nan(""));
    job.root_translation = &placed;
    job.target_pelvis = want.p[0];
    job.target_pelvis_rotation = want.R[0];
    job.target_head = want.p[15];
    double pelvis_error = -1;
    ASSERT_TRUE(job.Run(&pelvis_error));
    const Fk22 after = RunFk(L, placed);
    EXPECT_LT((after.p[15] - want.p[15]).norm(), 1e-9) << "trial " << trial;
    for (int j : {15, 1, 2, 16, 17})  // head, thighs, upper arms: the pose's orientations
      EXPECT_LT(MaxDiff(after.R[j], before.R[j]), 1e-9) << "joint " << j;
    EXPECT_LT(MaxDiff(L[0], want.R[0]), 1e-9);
    EXPECT_NEAR((after.p[0] - want.p[0]).norm(), pelvis_error, 1e-9);
    // The pelvis is off only along the spine1 -> head line, by the difference in reach.
    const double reach_pose = (after.p[15] - after.p[3]).norm();
    const double reach_want = (want.p[15] - (want.p[0] + want.R[0] * Smpl22().offsets[3])).norm();
    EXPECT_NEAR(pelvis_error, std::abs(reach_want - reach_pose), 1e-9);
    worst = std::max(worst, pelvis_error);
    for (int j = 0; j < kJ; ++j)
      if (j != 0 && j != 1 && j != 2 && j != 3 && j != 6 && j != 9 && j != 15 && j != 16 &&
          j != 17) {
        EXPECT_EQ(L[j], original[j]) << "joint " << j;
      }
  }
  EXPECT_LT(worst, 0.05);  // spine bends of this size change its reach by centimetres
  // A pose that meets its targets is left as it was.
  std::vector<Mat3> L = RandomPose(rng, 0.15);
  const std::vector<Mat3> original = L;
  const Vec3 root(0.2, 0.95, -0.1);
  const Fk22 f = RunFk(L, root);
  SpineIkJob job;
  job.skeleton = &Smpl22();
  job.local_rotations = L.data();
  Vec3 placed;
  job.root_translation = &placed;
  job.target_pelvis = f.p[0];
  job.target_pelvis_rotation = f.R[0];
  job.target_head = f.p[15];
  ASSERT_TRUE(job.Run());
  EXPECT_LT((placed - root).norm(), 1e-9);
  for (int j = 0; j < kJ; ++j) EXPECT_LT(MaxDiff(L[j], original[j]), 1e-9) << "joint " << j;
  // What Validate refuses, in words.
  std::string why;
  job.target_head.x() = std::nan("");
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("SpineIkJob: target_pelvis or target_head is not finite"), std::string::npos)
      << why;
  EXPECT_FALSE(job.Run());
  job.target_head = f.p[15];
  job.target_pelvis_rotation = 2.0 * f.R[0];
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("not a rotation"), std::string::npos) << why;
  job.target_pelvis_rotation = f.R[0];
  job.root_translation = nullptr;
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("root_translation is null"), std::string::npos) << why;
}

TEST(ArmIk, AnalyticHitsReachableTargetsAndOnlyArmJointsChange) {
  std::mt19937 rng(7);
  double worst = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const std::vector<Mat3> L0 = RandomPose(rng);
    std::vector<Mat3> L = L0;
    const Vec3 root(0.3, 0.9, -0.2);
    const Fk22 f0 = RunFk(L0, root);
    ArmIkJob job = MakeJob(&L, root, ReachableTarget(f0, 0, rng), ReachableTarget(f0, 1, rng));
    IkResult res;
    ASSERT_TRUE(job.Run(&res));
    const Fk22 f = RunFk(L, root);
    for (int side = 0; side < 2; ++side) {
      const double err = (f.p[SmplArm(side).wrist] - job.target_wrist[side]).norm();
      EXPECT_LT(err, 1e-6) << "trial " << trial << " side " << side;
      EXPECT_NEAR(res.error_after[side], err, 1e-12);
      EXPECT_NEAR(res.error_before[side],
                  (f0.p[SmplArm(side).wrist] - job.target_wrist[side]).norm(), 1e-12);
      worst = std::max(worst, err);
    }
    for (int j = 0; j < kJ; ++j) {
      if (IsArmJoint(j)) {
        EXPECT_LT((L[j].transpose() * L[j] - Mat3::Identity()).norm(), 1e-12);
        EXPECT_NEAR(L[j].determinant(), 1.0, 1e-12);
      } else {
        EXPECT_EQ(L[j], L0[j]) << "joint " << j << " changed";
      }
    }
  }
  EXPECT_LT(worst, 1e-9);  // exact up to rounding
}

TEST(ArmIk, AnalyticWorksOnAScaledSkeletonOfTheSameTopology) {
  Skeleton big = Smpl22();
  for (Vec3& o : big.offsets) o *= 1.3;
  std::mt19937 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<Mat3> L = RandomPose(rng);
    const Vec3 root(0, 1, 0);
    const Fk22 f0 = RunFk(L, root, big);
    ArmIkJob job = MakeJob(&L, root, Vec3::Zero(), Vec3::Zero());
    job.skeleton = &big;
    for (int side = 0; side < 2; ++side)
      job.target_wrist[side] =
          f0.p[SmplArm(side).shoulder] + 0.8 * Lengths(side, big) * RandomUnit(rng);
    ASSERT_TRUE(job.Run(nullptr));
    const Fk22 f = RunFk(L, root, big);
    for (int side = 0; side < 2; ++side)
      EXPECT_LT((f.p[SmplArm(side).wrist] - job.target_wrist[side]).norm(), 1e-9);
  }
}

TEST(ArmIk, UnreachableTargetsExtendTheArmTowardsThem) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const std::vector<Mat3> L0 = RandomPose(rng);
    std::vector<Mat3> L = L0;
    const Vec3 root(0, 0.9, 0);
    const Fk22 f0 = RunFk(L0, root);
    Vec3 dir[2];
    ArmIkJob job = MakeJob(&L, root, Vec3::Zero(), Vec3::Zero());
    for (int side = 0; side < 2; ++side) {
      dir[side] = RandomUnit(rng);
      const double far = (trial % 2 ? 1.05 : 3.0) * Lengths(side);
      job.target_wrist[side] = f0.p[SmplArm(side).shoulder] + far * dir[side];
    }
    ASSERT_TRUE(job.Run(nullptr));
    const Fk22 f = RunFk(L, root);
    for (int side = 0; side < 2; ++side) {
      const ArmJoints a = SmplArm(side);
      const Vec3 sw = f.p[a.wrist] - f.p[a.shoulder];
      ASSERT_TRUE(sw.allFinite());
      EXPECT_GT(sw.normalized().dot(dir[side]), 1 - 1e-12) << "the arm points at the target";
      EXPECT_NEAR(sw.norm(), job.max_extension * Lengths(side), 1e-9);
      EXPECT_LT(BendAngle(f, side), Deg2Rad(3.0)) << "nearly straight";
      EXPECT_GT(BendAngle(f, side), 0.0) << "but not singular";
    }
    for (int j = 0; j < kJ; ++j)
      if (!IsArmJoint(j)) {
        EXPECT_EQ(L[j], L0[j]);
      }
  }
}

TEST(ArmIk, TargetAtOrNearTheShoulderGivesFiniteRotations) {
  std::mt19937 rng(5);
  for (double d : {0.0, 1e-9, 0.01, 0.05}) {
    std::vector<Mat3> L = RandomPose(rng);
    const Vec3 root(0, 0.9, 0);
    const Fk22 f0 = RunFk(L, root);
    ArmIkJob job = MakeJob(&L, root, f0.p[16] + d * RandomUnit(rng), f0.p[17] + d * Vec3::UnitX());
    IkResult res;
    ASSERT_TRUE(job.Run(&res));
    for (int j = 0; j < kJ; ++j) {
      ASSERT_TRUE(L[j].allFinite()) << "d " << d << " joint " << j;
      EXPECT_LT((L[j].transpose() * L[j] - Mat3::Identity()).norm(), 1e-12);
    }
    EXPECT_TRUE(std::isfinite(res.error_after[0]) && std::isfinite(res.error_after[1]));
    // The closest the arm can fold: |upper - fore| plus the margin.
    const Fk22 f = RunFk(L, root);
    const double la = Smpl22().offsets[18].norm(), lb = Smpl22().offsets[20].norm();
    EXPECT_NEAR((f.p[20] - f.p[16]).norm(),
                std::max(d, std::abs(la - lb) + (1 - job.max_extension) * (la + lb)), 1e-9);
  }
}

TEST(ArmIk, ElbowSwivelIsPreserved) {
  std::mt19937 rng(13);
  int checked = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const std::vector<Mat3> L0 = RandomPose(rng);
    std::vector<Mat3> L = L0;
    const Vec3 root(0, 0.9, 0);
    const Fk22 f0 = RunFk(L0, root);
    ArmIkJob job = MakeJob(&L, root, ReachableTarget(f0, 0, rng), ReachableTarget(f0, 1, rng));
    ASSERT_TRUE(job.Run(nullptr));
    const Fk22 f = RunFk(L, root);
    for (int side = 0; side < 2; ++side) {
      const ArmJoints a = SmplArm(side);
      const Vec3 s = f0.p[a.shoulder];
      const Vec3 x = (job.target_wrist[side] - s).normalized();
      Vec3 in = f0.p[a.elbow] - s, out = f.p[a.elbow] - s;
      in -= in.dot(x) * x;
      out -= out.dot(x) * x;
      if (in.norm() < 1e-3) continue;  // the network's elbow on the target line: no swivel
      ++checked;
      // Same side of the shoulder-target line and in the same plane.
      EXPECT_GT(in.normalized().dot(out.normalized()), 1 - 1e-9) << "trial " << trial;
      EXPECT_GT(out.norm(), 1e-4);
    }
  }
  EXPECT_GT(checked, 500);
}

TEST(ArmIk, ElbowFlexesAboutItsOwnHinge) {
  // The elbow's local rotation changes by a rotation about the network's bend axis (in the
  // shoulder frame), so the forearm's twist is untouched.
  std::mt19937 rng(17);
  for (int trial = 0; trial < 100; ++trial) {
    const std::vector<Mat3> L0 = RandomPose(rng);
    std::vector<Mat3> L = L0;
    const Vec3 root(0, 0.9, 0);
    const Fk22 f0 = RunFk(L0, root);
    ArmIkJob job = MakeJob(&L, root, ReachableTarget(f0, 0, rng), ReachableTarget(f0, 1, rng));
    ASSERT_TRUE(job.Run(nullptr));
    for (int side = 0; side < 2; ++side) {
      const ArmJoints a = SmplArm(side);
      // Bend axis in the shoulder frame: upper arm x forearm, both in that frame.
      const Vec3 up = Smpl22().offsets[a.elbow];
      const Vec3 fore = L0[a.elbow] * Smpl22().offsets[a.wrist];
      const Vec3 hinge = up.cross(fore).normalized();
      const Eigen::AngleAxisd change(Mat3(L[a.elbow] * L0[a.elbow].transpose()));
      if (change.angle() < 1e-6) continue;
      EXPECT_GT(std::abs(change.axis().dot(hinge)), 1 - 1e-9);
    }
  }
}

TEST(ArmIk, StraightArmFallsBackToTheRestHinge) {
  // Straighten both elbows exactly (SMPL's rest arm is slightly bent), so the network's pose
  // gives no bend axis.
  const Skeleton& skel = Smpl22();
  std::vector<Mat3> L(kJ, Mat3::Identity());
  for (int side = 0; side < 2; ++side) {
    const ArmJoints a = SmplArm(side);
    L[a.elbow] =
        Quat::FromTwoVectors(skel.offsets[a.wrist], skel.offsets[a.elbow]).toRotationMatrix();
  }
  const std::vector<Mat3> L0 = L;
  const Vec3 root(0, 0.9, 0);
  const Fk22 f0 = RunFk(L, root);
  EXPECT_LT(BendAngle(f0, 0) + BendAngle(f0, 1), 1e-9);
  ArmIkJob job =
      MakeJob(&L, root, f0.p[16] + Vec3(0.25, -0.25, 0.15), f0.p[17] + Vec3(-0.2, -0.3, 0.1));
  ASSERT_TRUE(job.Run(nullptr));
  const Fk22 f = RunFk(L, root);
  for (int side = 0; side < 2; ++side) {
    const ArmJoints a = SmplArm(side);
    EXPECT_LT((f.p[a.wrist] - job.target_wrist[side]).norm(), 1e-9);
    // The change of the elbow's rotation (in the shoulder frame) is about the rest hinge: the
    // upper arm crossed with the body's forward direction.
    const Vec3 hinge = skel.offsets[a.elbow].cross(Vec3::UnitZ()).normalized();
    const Eigen::AngleAxisd flex(Mat3(L[a.elbow] * L0[a.elbow].transpose()));
    EXPECT_GT(flex.angle(), 0.1);
    EXPECT_GT(flex.axis().dot(hinge), 1 - 1e-9);
    // It bends forward (+Z, the body's facing direction), as an elbow does.
    const Vec3 fore = L0[a.elbow] * skel.offsets[a.wrist];
    EXPECT_GT((L[a.elbow] * skel.offsets[a.wrist]).z(), fore.z() + 0.05);
  }
}

TEST(ArmIk, ExactInputIsLeftUnchanged) {
  // Not Adam: it normalises the gradient, so it steps by about learning_rate even when the
  // wrist is within rounding of the target (AdamDriftsFromExactInput).
  std::mt19937 rng(19);
  for (IkMethod m : {IkMethod::kAnalytic, IkMethod::kLevenbergMarquardt}) {
    for (int trial = 0; trial < 50; ++trial) {
      const std::vector<Mat3> L0 = RandomPose(rng);
      std::vector<Mat3> L = L0;
      const Vec3 root(0.1, 0.9, 0.4);
      const Fk22 f0 = RunFk(L0, root);
      ArmIkJob job = MakeJob(&L, root, f0.p[20], f0.p[21]);
      job.method = m;
      IkResult res;
      ASSERT_TRUE(job.Run(&res));
      EXPECT_LT(res.error_before[0] + res.error_before[1], 1e-12);
      for (int j = 0; j < kJ; ++j)
        EXPECT_LT(MaxDiff(L[j], L0[j]), 1e-9) << IkMethodName(m) << " joint " << j;
    }
  }
}

TEST(ArmIk, AdamDriftsFromExactInputByAboutTheLearningRate) {
  std::mt19937 rng(53);
  const std::vector<Mat3> L0 = RandomPose(rng);
  const Vec3 root(0, 0.9, 0);
  const Fk22 f0 = RunFk(L0, root);
  std::vector<Mat3> L = L0;
  ArmIkJob job = MakeJob(&L, root, f0.p[20], f0.p[21]);
  job.method = IkMethod::kAdam;
  job.iterations = 5;
  job.learning_rate = 1e-3;
  IkResult res;
  ASSERT_TRUE(job.Run(&res));
  for (int j = 16; j <= 19; ++j) {
    const double turned = Eigen::AngleAxisd(Mat3(L[j] * L0[j].transpose())).angle();
    EXPECT_LT(turned, 5 * 1e-3 * std::sqrt(3.0) * 3.2);  // |Adam step| <= ~3.2 lr per component
  }
  EXPECT_LT(res.error_after[0] + res.error_after[1], 0.01);
}

TEST(ArmIk, ArmsAreIndependent) {
  std::mt19937 rng(23);
  const std::vector<Mat3> L0 = RandomPose(rng);
  const Vec3 root(0, 0.9, 0);
  const Fk22 f0 = RunFk(L0, root);
  const Vec3 right = ReachableTarget(f0, 1, rng);
  std::vector<Mat3> A = L0, B = L0;
  ArmIkJob ja = MakeJob(&A, root, ReachableTarget(f0, 0, rng), right);
  ArmIkJob jb = MakeJob(&B, root, ReachableTarget(f0, 0, rng), right);
  ASSERT_TRUE(ja.Run(nullptr));
  ASSERT_TRUE(jb.Run(nullptr));
  EXPECT_EQ(A[17], B[17]);
  EXPECT_EQ(A[19], B[19]);
  EXPECT_GT(MaxDiff(A[16], B[16]), 1e-6);
}

TEST(ArmIk, AdamJacobianMatchesFiniteDifferences) {
  std::mt19937 rng(29);
  for (bool collar : {false, true}) {
    for (int trial = 0; trial < 20; ++trial) {
      std::vector<Mat3> L = RandomPose(rng, 0.8);
      if (trial == 0) L[16] = L[18] = L[13] = Mat3::Identity();  // the series branch near zero
      if (trial == 1) L[18] = AxisAngleToMatrix(Vec3(2.5, 1.0, -0.5));  // a large angle
      const Vec3 root(0.2, 0.9, -0.1);
      const int side = trial % 2;
      const ArmModel m = ArmModel::Make(Smpl22(), L.data(), root, side, collar);
      ASSERT_EQ(m.num_joints, collar ? 3 : 2);
      const int n = 3 * m.num_joints;
      std::vector<double> theta(n), J(3 * n);
      for (int k = 0; k < m.num_joints; ++k) {
        const Vec3 aa = MatrixToAxisAngle(L[m.joints[k]]);
        for (int i = 0; i < 3; ++i) theta[3 * k + i] = aa[i];
      }
      // The model reproduces FK.
      const Vec3 w = m.Wrist(theta.data(), J.data());
      EXPECT_LT((w - RunFk(L, root).p[SmplArm(side).wrist]).norm(), 1e-12);
      const double h = 1e-6;
      for (int k = 0; k < n; ++k) {
        std::vector<double> tp = theta, tm = theta;
        tp[k] += h;
        tm[k] -= h;
        const Vec3 fd = (m.Wrist(tp.data(), nullptr) - m.Wrist(tm.data(), nullptr)) / (2 * h);
        for (int i = 0; i < 3; ++i)
          EXPECT_NEAR(J[3 * k + i], fd[i], 1e-8)
              << "collar " << collar << " trial " << trial << " param " << k << " row " << i;
      }
    }
  }
}

// A network-like case: the truth pose, and a prediction whose arm joints are off by a few
// degrees so the wrists miss by centimetres; the targets are the truth wrists (reachable, as
// the shoulders have not moved).
struct NoisyCase {
  std::vector<Mat3> truth, net;
  Vec3 root;
  Vec3 target[2];
};

NoisyCase MakeNoisyCase(std::mt19937& rng, double sigma) {
  NoisyCase c;
  c.truth = RandomPose(rng);
  c.root = Vec3(0, 0.9, 0);
  c.net = c.truth;
  std::normal_distribution<double> n(0, sigma);
  for (int j : {16, 17, 18, 19})
    c.net[j] = AxisAngleToMatrix(Vec3(n(rng), n(rng), n(rng))) * c.net[j];
  const Fk22 f = RunFk(c.truth, c.root);
  c.target[0] = f.p[20];
  c.target[1] = f.p[21];
  return c;
}

TEST(ArmIk, AdamReducesTheErrorAlmostMonotonically) {
  std::mt19937 rng(31);
  for (int trial = 0; trial < 20; ++trial) {
    const NoisyCase c = MakeNoisyCase(rng, 0.1);
    std::vector<double> err;
    for (int iters = 0; iters <= 40; ++iters) {
      std::vector<Mat3> L = c.net;
      ArmIkJob job = MakeJob(&L, c.root, c.target[0], c.target[1]);
      job.method = IkMethod::kAdam;
      job.iterations = iters;
      job.learning_rate = 0.01;
      IkResult res;
      ASSERT_TRUE(job.Run(&res));
      EXPECT_EQ(res.iterations, iters);
      err.push_back(res.error_after[0] + res.error_after[1]);
      for (int j = 0; j < kJ; ++j)
        if (!IsArmJoint(j)) {
          EXPECT_EQ(L[j], c.net[j]);
        }
    }
    // Adam's steps are about learning_rate per parameter, so it falls steadily while far from
    // the target, then its momentum makes it circle around it.
    for (std::size_t i = 1; i < err.size() && err[i - 1] > 0.5 * err[0]; ++i)
      EXPECT_LT(err[i], err[i - 1]) << "trial " << trial << " iteration " << i;
    EXPECT_LT(*std::min_element(err.begin(), err.end()), 0.25 * err.front()) << "trial " << trial;
    EXPECT_LT(err.back(), err.front());
  }
}

TEST(ArmIk, AdamWithThePapersSettingsHelpsALittle) {
  std::mt19937 rng(37);
  for (int trial = 0; trial < 20; ++trial) {
    const NoisyCase c = MakeNoisyCase(rng, 0.1);
    std::vector<Mat3> L = c.net;
    ArmIkJob job = MakeJob(&L, c.root, c.target[0], c.target[1]);
    job.method = IkMethod::kAdam;  // defaults: 5 iterations, learning rate 1e-3
    IkResult res;
    ASSERT_TRUE(job.Run(&res));
    EXPECT_EQ(res.iterations, 5);
    for (int side = 0; side < 2; ++side) EXPECT_LT(res.error_after[side], res.error_before[side]);
  }
}

TEST(ArmIk, LevenbergMarquardtConverges) {
  std::mt19937 rng(41);
  for (bool collar : {false, true}) {
    for (int trial = 0; trial < 100; ++trial) {
      const NoisyCase c = MakeNoisyCase(rng, 0.15);
      std::vector<Mat3> L = c.net;
      ArmIkJob job = MakeJob(&L, c.root, c.target[0], c.target[1]);
      job.method = IkMethod::kLevenbergMarquardt;
      job.use_collars = collar;
      IkResult res;
      ASSERT_TRUE(job.Run(&res));
      const Fk22 f = RunFk(L, c.root);
      for (int side = 0; side < 2; ++side) {
        EXPECT_LT((f.p[SmplArm(side).wrist] - c.target[side]).norm(), 1e-4) << trial;
        EXPECT_LT(res.error_after[side], 1e-4);
      }
      EXPECT_LE(res.iterations, job.lm_iterations);
      for (int j = 0; j < kJ; ++j)
        if (!IsArmJoint(j) && !(collar && (j == 13 || j == 14))) {
          EXPECT_EQ(L[j], c.net[j]);
        }
    }
  }
}

TEST(ArmIk, WristOrientationIsMetExactly) {
  std::mt19937 rng(43);
  for (IkMethod m : {IkMethod::kAnalytic, IkMethod::kAdam, IkMethod::kLevenbergMarquardt}) {
    for (int trial = 0; trial < 20; ++trial) {
      const NoisyCase c = MakeNoisyCase(rng, 0.1);
      std::vector<Mat3> L = c.net;
      const Mat3 Tl = AxisAngleToMatrix(Vec3(RandomUnit(rng) * 2.0));
      ArmIkJob job = MakeJob(&L, c.root, c.target[0], c.target[1]);
      job.method = m;
      job.target_wrist_rotation[0] = &Tl;  // left only
      ASSERT_TRUE(job.Run(nullptr));
      const Fk22 f = RunFk(L, c.root);
      EXPECT_LT(MaxDiff(f.R[20], Tl), 1e-12) << IkMethodName(m);
      EXPECT_EQ(L[21], c.net[21]) << "no target rotation: the right wrist is untouched";
    }
  }
}

TEST(ArmIk, CollarsHelpOnlyWhenTheTargetIsOutOfReach) {
  std::mt19937 rng(47);
  int helped = 0;
  for (int trial = 0; trial < 100; ++trial) {
    const std::vector<Mat3> L0 = RandomPose(rng);
    const Vec3 root(0, 0.9, 0);
    const Fk22 f0 = RunFk(L0, root);
    // Reachable: collars untouched, exact.
    {
      std::vector<Mat3> L = L0;
      ArmIkJob job = MakeJob(&L, root, ReachableTarget(f0, 0, rng), ReachableTarget(f0, 1, rng));
      job.use_collars = true;
      IkResult res;
      ASSERT_TRUE(job.Run(&res));
      EXPECT_EQ(L[13], L0[13]);
      EXPECT_EQ(L[14], L0[14]);
      EXPECT_LT(res.error_after[0] + res.error_after[1], 1e-9);
    }
    // Out of reach: the collar swings the shoulder towards the target.
    Vec3 t[2];
    for (int side = 0; side < 2; ++side)
      t[side] = f0.p[SmplArm(side).shoulder] + 1.1 * Lengths(side) * RandomUnit(rng);
    std::vector<Mat3> A = L0, B = L0;
    ArmIkJob ja = MakeJob(&A, root, t[0], t[1]);
    ArmIkJob jb = MakeJob(&B, root, t[0], t[1]);
    jb.use_collars = true;
    IkResult ra, rb;
    ASSERT_TRUE(ja.Run(&ra));
    ASSERT_TRUE(jb.Run(&rb));
    for (int side = 0; side < 2; ++side) {
      EXPECT_LE(rb.error_after[side], ra.error_after[side] + 1e-12);
      helped += rb.error_after[side] < ra.error_after[side] - 1e-3;
      const Eigen::AngleAxisd turn(Mat3(B[13 + side] * L0[13 + side].transpose()));
      EXPECT_LE(turn.angle(), jb.max_collar_angle + 1e-9);
    }
    for (int j = 0; j < kJ; ++j)
      if (!IsArmJoint(j) && j != 13 && j != 14) {
        EXPECT_EQ(B[j], L0[j]);
      }
  }
  EXPECT_GT(helped, 100);
}

TEST(ArmIk, ValidateRejectsBadJobsWithAReason) {
  std::vector<Mat3> L(kJ, Mat3::Identity());
  const std::vector<Mat3> L0 = L;
  const Vec3 t(0.5, 1.0, 0.2);
  auto expect_reject = [&](ArmIkJob job, const std::string& word) {
    std::string why;
    EXPECT_FALSE(job.Validate(&why)) << word;
    EXPECT_NE(why.find(word), std::string::npos) << "reason: " << why;
    EXPECT_FALSE(job.Validate(nullptr));
    IkResult res;
    res.iterations = 42;
    EXPECT_FALSE(job.Run(&res));
    EXPECT_EQ(res.iterations, 42) << "result untouched";
    EXPECT_EQ(L, L0) << "rotations untouched";
  };
  const ArmIkJob good = MakeJob(&L, Vec3::Zero(), t, -t);
  std::string why;
  EXPECT_TRUE(good.Validate(&why)) << why;

  ArmIkJob j = good;
  j.skeleton = nullptr;
  expect_reject(j, "skeleton is null");
  j = good;
  j.local_rotations = nullptr;
  expect_reject(j, "local_rotations is null");
  j = good;
  j.target_wrist[1].y() = std::nan("");
  expect_reject(j, "target_wrist[1]");
  j = good;
  j.target_wrist[0].x() = INFINITY;
  expect_reject(j, "target_wrist[0]");
  j = good;
  j.root_translation.z() = std::nan("");
  expect_reject(j, "root_translation");

  std::vector<Mat3> bad = L;
  bad[5](1, 1) = std::nan("");
  j = good;
  j.local_rotations = bad.data();
  expect_reject(j, "joint 5");

  Skeleton small = Smpl22();
  small.parents.pop_back();
  small.offsets.pop_back();
  small.names.pop_back();
  j = good;
  j.skeleton = &small;
  expect_reject(j, "22-joint");

  Skeleton rewired = Smpl22();
  rewired.parents[18] = 13;
  j = good;
  j.skeleton = &rewired;
  expect_reject(j, "left arm");

  Skeleton zero = Smpl22();
  zero.offsets[21] = Vec3::Zero();
  j = good;
  j.skeleton = &zero;
  expect_reject(j, "zero length");

  const Mat3 scaled = 2.0 * Mat3::Identity();
  j = good;
  j.target_wrist_rotation[0] = &scaled;
  expect_reject(j, "not a rotation");
  const Mat3 mirror = Vec3(1, 1, -1).asDiagonal();
  j = good;
  j.target_wrist_rotation[1] = &mirror;
  expect_reject(j, "not a rotation");

  j = good;
  j.method = IkMethod::kAdam;
  j.learning_rate = 0;
  expect_reject(j, "learning_rate");
  j.learning_rate = 0.1;
  j.iterations = -1;
  expect_reject(j, "iterations");
  j = good;
  j.method = IkMethod::kLevenbergMarquardt;
  j.lm_regularization = -1;
  expect_reject(j, "lm_regularization");
  j = good;
  j.max_extension = 1.5;
  expect_reject(j, "max_extension");
}

TEST(ArmIk, MethodNamesRoundTrip) {
  for (IkMethod m : {IkMethod::kAnalytic, IkMethod::kAdam, IkMethod::kLevenbergMarquardt}) {
    IkMethod back = IkMethod::kAnalytic;
    ASSERT_TRUE(ParseIkMethod(IkMethodName(m), &back));
    EXPECT_EQ(back, m);
  }
  IkMethod out = IkMethod::kAdam;
  EXPECT_FALSE(ParseIkMethod("newton", &out));
  EXPECT_EQ(out, IkMethod::kAdam);
}

// A standing body (knees a little bent, feet on the floor at y = 0) whose pose glides along +x
// at `speed` m/s for `frames` frames at 60 Hz, through FootPlantJob: returns the left ankle per
// frame (after the job), and the pose's own.
struct Glide {
  std::vector<Vec3> ankle, pose_ankle;
  std::vector<bool> planted;
};
// With `stands`: the model's probability, per frame, that both feet stand.
Glide GlideThroughPlant(double speed, int frames, double lift_at_frame = -1,
                        const std::function<double(int)>& stands = {}, double follow_s = 0) {
  std::vector<Mat3> rest(kJ, Mat3::Identity());
  for (int side = 0; side < 2; ++side) {
    rest[smpl::kLeftHip + side] = AxisRotation(0, -0.35);
    rest[smpl::kLeftKnee + side] = AxisRotation(0, 0.7);
    rest[smpl::kLeftAnkle + side] = AxisRotation(0, -0.35);
  }
  const Fk22 at_zero = RunFk(rest, Vec3::Zero());
  const double drop = kSmplFootContact - at_zero.p[smpl::kLeftFoot].y();
  FootPlantState state;
  Glide g;
  for (int f = 0; f < frames; ++f) {
    std::vector<Mat3> L = rest;
    Vec3 root(speed * f / 60.0, drop, 0);
    if (lift_at_frame >= 0 && f >= lift_at_frame) root.y() += 0.2;  // the body jumps
    FootPlantJob job;
    job.legs.skeleton = &Smpl22();
    job.legs.local_rotations = L.data();
    job.legs.root_translation = root;
    job.state = &state;
    job.anchor_follow_s = follow_s;
    double p[2];
    if (stands) {
      p[0] = p[1] = stands(f);
      job.stand_probability = p;
    }
    EXPECT_TRUE(job.Run());
    g.ankle.push_back(RunFk(L, root).p[smpl::kLeftAnkle]);
    g.pose_ankle.push_back(RunFk(rest, root).p[smpl::kLeftAnkle]);
    g.planted.push_back(state.foot[0].planted);
  }
  return g;
}

// A foot that slides slowly along the floor is held where it landed until the pose has carried
// it release_distance away; then it comes back onto the pose's foot over ease_s, without a
// jump, and lands again.
TEST(FootPlant, HoldsASlidingFootAndEasesItBack) {
  const double speed = 0.15;  // m/s: slower than contact_speed (0.3)
  const Glide g = GlideThroughPlant(speed, 120);
  ASSERT_FALSE(g.planted[0]);  // no speed is known in the first frame
  ASSERT_TRUE(g.planted[1]);
  int released = -1;
  for (int f = 1; f < 120 && released < 0; ++f) {
    if (!g.planted[f]) {
      released = f;
      break;
    }
    EXPECT_LT((g.ankle[f] - g.ankle[1]).norm(), 1e-6) << "frame " << f;  // it does not slide
  }
  // Released once the pose's ankle is 10 cm away: 0.1 / 0.15 * 60 = 40 frames after landing.
  ASSERT_GT(released, 38);
  ASSERT_LT(released, 44);
  double worst_step = 0;
  for (int f = 2; f < 120; ++f)
    worst_step = std::max(worst_step, (g.ankle[f] - g.ankle[f - 1]).norm());
  EXPECT_LT(worst_step, 0.03) << "the foot jumps";  // 10 cm eased over 9 frames
  // A few frames after the release the foot is on the pose's foot, or planted again there.
  bool replanted = false;
  for (int f = released + 1; f < 120; ++f) replanted |= g.planted[f];
  EXPECT_TRUE(replanted);
}

// A foot that moves fast (a step) or is off the floor is the pose's own, exactly.
TEST(FootPlant, LeavesSteppingAndLiftedFeetAlone) {
  const Glide fast = GlideThroughPlant(0.6, 30);
  for (int f = 0; f < 30; ++f) {
    EXPECT_FALSE(fast.planted[f]);
    EXPECT_LT((fast.ankle[f] - fast.pose_ankle[f]).norm(), 1e-12);
  }
  // Planted, then the body jumps 20 cm: released at once, and eased back up to the pose.
  const Glide jump = GlideThroughPlant(0.05, 60, 20);
  EXPECT_TRUE(jump.planted[19]);
  EXPECT_FALSE(jump.planted[20]);
  EXPECT_LT((jump.ankle[59] - jump.pose_ankle[59]).norm(), 1e-9);
}

// With the model's stand probabilities the feet stand when the model says so, whatever their
// speed: planted from the first frame at 0.6 m/s (too fast for the speed rule), held while the
// probability stays above stand_probability_off, released as it falls below; never planted
// when the model says the feet are lifted, however slowly they move.
TEST(FootPlant, StandProbabilitiesDecideContacts) {
  const Glide held = GlideThroughPlant(0.6, 20, -1, [](int f) { return f < 6 ? 0.9 : 0.1; });
  for (int f = 0; f < 6; ++f) {
    EXPECT_TRUE(held.planted[f]) << f;
    EXPECT_LT((held.ankle[f] - held.ankle[0]).norm(), 1e-6) << f;
  }
  EXPECT_FALSE(held.planted[6]);
  const Glide hysteresis = GlideThroughPlant(0.15, 20, -1, [](int f) { return f < 2 ? 0.9 : 0.4; });
  for (int f = 0; f < 20; ++f) EXPECT_TRUE(hysteresis.planted[f]) << f;
  const Glide late = GlideThroughPlant(0.15, 20, -1, [](int f) { return f < 5 ? 0.4 : 0.9; });
  EXPECT_FALSE(late.planted[4]);  // 0.4 never plants
  EXPECT_TRUE(late.planted[5]);
  const Glide lifted = GlideThroughPlant(0.05, 30, -1, [](int) { return 0.1; });
  for (int f = 0; f < 30; ++f) {
    EXPECT_FALSE(lifted.planted[f]) << f;
    EXPECT_LT((lifted.ankle[f] - lifted.pose_ankle[f]).norm(), 1e-12);
  }
}

// anchor_follow_s: a held foot creeps after the pose's, with that time constant: after 0.5 s
// (one time constant) of a glide at 0.15 m/s it has come 1 - 1/e of the way from where a held
// foot would be, less than the pose's foot has moved, and it stays held.
TEST(FootPlant, AFollowingAnchorCreepsAfterThePose) {
  const Glide held = GlideThroughPlant(0.15, 32);
  const Glide follows = GlideThroughPlant(0.15, 32, -1, {}, 0.5);
  ASSERT_TRUE(follows.planted[31]);
  const double moved = (follows.ankle[31] - follows.ankle[1]).norm();
  const double pose_moved = (follows.pose_ankle[31] - follows.pose_ankle[1]).norm();  // 7.5 cm
  EXPECT_LT((held.ankle[31] - held.ankle[1]).norm(), 1e-6);
  EXPECT_GT(moved, 0.2 * pose_moved);
  EXPECT_LT(moved, 0.6 * pose_moved);
}

TEST(FootPlant, ValidateRejectsBadJobsWithAReason) {
  std::vector<Mat3> L(kJ, Mat3::Identity());
  FootPlantState state;
  FootPlantJob job;
  job.legs.skeleton = &Smpl22();
  job.legs.local_rotations = L.data();
  std::string why;
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("state is null"), std::string::npos) << why;
  job.state = &state;
  EXPECT_TRUE(job.Validate(&why)) << why;
  job.dt = 0;
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("dt"), std::string::npos);
  job.dt = 1.0 / 60;
  job.release_height = 0.01;
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("release_height"), std::string::npos);
  job.release_height = 0.06;
  job.contact_speed = std::nan("");
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_FALSE(job.Run());
  job.contact_speed = 0.5;
  const double bad[2] = {0.5, 1.5};
  job.stand_probability = bad;
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("stand probability"), std::string::npos) << why;
  job.stand_probability = nullptr;
  job.stand_probability_off = 0.7;  // above stand_probability_on
  EXPECT_FALSE(job.Validate(&why));
  EXPECT_NE(why.find("stand probabilities"), std::string::npos) << why;
  job.stand_probability_off = 0.3;
  job.legs.floor_y = std::nan("");
  EXPECT_FALSE(job.Validate(&why));
}

}  // namespace
}  // namespace ap
