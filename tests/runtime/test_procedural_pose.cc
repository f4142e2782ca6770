// The IK-only baseline through the pose engine: the head joint takes the tracked orientation,
// the pelvis heading follows the head's with the set lag, the wrists reach their trackers, the
// knees bend when the head is low, the outputs are rotations; and HeadingAngle.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/features.h"
#include "runtime/procedural_pose.h"

namespace ap {
namespace {

// SMPL's rest pose standing on the floor (lower foot joint at the data's 4.5 cm), the head
// joint turned by `head` (its global orientation; the rest frames are identity).
TrackerFrame StandingTrackers(double t, const Mat3& head, double lower = 0) {
  const auto rest = Smpl22().RestPositions();
  const double lift =
      0.045 - std::min(rest[smpl::kLeftFoot].y(), rest[smpl::kRightFoot].y()) - lower;
  TrackerFrame f;
  f.time = t;
  const int joints[3] = {15, 20, 21};
  for (int i = 0; i < 3; ++i) f.trackers[i].position = rest[joints[i]] + Vec3(0.4, lift, -1.0);
  // Hands a little in front of the hips, as when holding controllers.
  f.trackers[1].position = rest[15] + Vec3(0.4 + 0.2, lift - 0.5, -1.0 + 0.25);
  f.trackers[2].position = rest[15] + Vec3(0.4 - 0.2, lift - 0.5, -1.0 + 0.25);
  f.trackers[0].rotation = Quat(head);
  return f;
}

double Yaw(const Mat3& R) { return HeadingAngle(R); }

TEST(HeadingAngle, OfTheForwardAxisOrTheUpAxisWhenLookingStraightDownOrUp) {
  for (double yaw : {0.0, 0.7, -2.5, 3.0}) {
    EXPECT_NEAR(HeadingAngle(AxisRotation(1, yaw)), yaw, 1e-12);
    // Pitch and roll (yaw-pitch-roll order) do not change it.
    const Mat3 R = AxisRotation(1, yaw) * AxisRotation(0, 0.6) * AxisRotation(2, -0.4);
    EXPECT_NEAR(HeadingAngle(R), yaw, 1e-12);
    // Straight down (+90 deg about X turns +Z to -Y) and straight up: the up axis decides.
    EXPECT_NEAR(HeadingAngle(AxisRotation(1, yaw) * AxisRotation(0, kPi / 2)), yaw, 1e-9);
    EXPECT_NEAR(HeadingAngle(AxisRotation(1, yaw) * AxisRotation(0, -kPi / 2)), yaw, 1e-9);
  }
}

TEST(ProceduralPose, HeadOrientationIsMetAndThePelvisFollowsTheHeading) {
  auto engine = MakeProceduralEngine();
  const double turn = 0.8;
  const Mat3 head = AxisRotation(1, turn) * AxisRotation(0, 0.35) * AxisRotation(2, 0.2);
  std::vector<double> pelvis_yaw;
  for (int i = 0; i < 240; ++i) {  // 1 s facing +Z, then 3 s with the head turned
    const TrackerFrame f = StandingTrackers(i / 60.0, i < 60 ? Mat3::Identity() : head);
    ASSERT_EQ(engine->Push(f), 1);
    const BodyPose& b = engine->pose();
    const Mat3 want = f.trackers[0].rotation.toRotationMatrix();
    ASSERT_LT((b.global[smpl::kHead] - want).norm(), 1e-6) << i;  // float features and targets
    EXPECT_LT((b.position[smpl::kHead] - f.trackers[0].position).norm(), 1e-9) << i;
    if (i < 60) {  // the arm IK reaches the wrists (once the body turns they are behind it)
      EXPECT_LT((b.position[smpl::kLeftWrist] - f.trackers[1].position).norm(), 1e-6) << i;
      EXPECT_LT((b.position[smpl::kRightWrist] - f.trackers[2].position).norm(), 1e-6) << i;
    }
    // The pelvis stays upright: its up axis is +Y.
    EXPECT_LT((b.global[smpl::kPelvis].col(1) - Vec3::UnitY()).norm(), 1e-6) << i;
    pelvis_yaw.push_back(Yaw(b.global[smpl::kPelvis]));
  }
  EXPECT_NEAR(pelvis_yaw[59], 0.0, 1e-6);
  // First-order lag of 0.3 s: 1 - exp(-1/18) of the turn after one frame, about 63% after
  // 0.3 s, all of it after 3 s; never overshooting.
  EXPECT_NEAR(pelvis_yaw[60], turn * (1 - std::exp(-1.0 / 18)), 1e-6);
  EXPECT_NEAR(pelvis_yaw[60 + 17], turn * (1 - std::exp(-1.0)), 1e-6);
  EXPECT_NEAR(pelvis_yaw.back(), turn, 1e-3);
  for (std::size_t i = 61; i < pelvis_yaw.size(); ++i) {
    if (i < 150) {  // steps well above float noise
      EXPECT_GT(pelvis_yaw[i], pelvis_yaw[i - 1]);
    }
    EXPECT_LE(pelvis_yaw[i], turn + 1e-6);
  }
  // With the pelvis turned, the spine carries the head's pitch and roll: the pelvis-to-head
  // rotation has no yaw left, and the spine bends (not only the neck).
  const BodyPose& b = engine->pose();
  const Mat3 rel = b.global[smpl::kPelvis].transpose() * b.global[smpl::kHead];
  EXPECT_NEAR(Yaw(rel), 0.0, 1e-3);
  EXPECT_GT(Eigen::AngleAxisd(b.local[smpl::kSpine2]).angle(), 0.02);
}

TEST(ProceduralPose, StandsOnTheFloorAndCrouchesWhenTheHeadIsLow) {
  for (double lower : {0.0, 0.15, 0.4}) {
    auto engine = MakeProceduralEngine();
    const TrackerFrame f = StandingTrackers(0, Mat3::Identity(), lower);
    engine->Push(f);
    const BodyPose& b = engine->pose();
    EXPECT_LT((b.position[smpl::kHead] - f.trackers[0].position).norm(), 1e-9);
    const double foot = std::min(b.position[smpl::kLeftFoot].y(), b.position[smpl::kRightFoot].y());
    EXPECT_NEAR(foot, 0.045, 1e-6) << lower;  // the feet stay on the floor
    const double knee = Eigen::AngleAxisd(b.local[smpl::kLeftKnee]).angle();
    if (lower == 0) {
      EXPECT_LT(knee, 1e-9);
    } else {
      EXPECT_GT(knee, 0.3) << lower;
      // The knee goes forward (+Z, the body faces +Z), the ankle stays under the hip.
      EXPECT_GT(b.position[smpl::kLeftKnee].z(), b.position[smpl::kLeftHip].z() + 0.05);
    }
  }
}

TEST(ProceduralPose, OutputsAreRotationsForAnyHeadPose) {
  ProceduralPoseModel model;
  std::vector<float> x(54, 0.0f);
  float out[kTargetDim];
  for (int i = 0; i < 200; ++i) {
    const Mat3 head = AxisRotation(1, 0.1 * i) * AxisRotation(0, 0.05 * i - 5) *
                      AxisRotation(2, std::sin(0.3 * i));
    TrackerPose p[3];
    p[0].rotation = head;
    p[0].position = Vec3(0, 0.5 + 0.01 * i, 0);  // from deep crouch to above standing height
    TrackerFeatures(p, p, 3, x.data());
    model.Push(x.data(), out);
    for (int j = 0; j < smpl::kNumJoints; ++j) {
      const Eigen::Map<const Eigen::Vector3f> c0(out + 6 * j), c1(out + 6 * j + 3);
      ASSERT_TRUE(c0.allFinite() && c1.allFinite());
      EXPECT_NEAR(c0.norm(), 1.0f, 1e-5f) << i << " " << j;
      EXPECT_NEAR(c1.norm(), 1.0f, 1e-5f) << i << " " << j;
      EXPECT_NEAR(c0.dot(c1), 0.0f, 1e-5f) << i << " " << j;
    }
  }
}

TEST(ProceduralPose, ResetStartsANewStreamAtTheHeadsHeading) {
  ProceduralPoseModel model;
  std::vector<float> x(54);
  float out[kTargetDim];
  TrackerPose p[3];
  p[0].position = Vec3(0, 1.5, 0);
  TrackerFeatures(p, p, 3, x.data());
  model.Push(x.data(), out);
  p[0].rotation = AxisRotation(1, 1.5);
  TrackerFeatures(p, p, 3, x.data());
  model.Push(x.data(), out);
  EXPECT_LT(model.pelvis_yaw(), 0.2);  // following, lagging
  model.Reset();
  model.Push(x.data(), out);
  EXPECT_NEAR(model.pelvis_yaw(), 1.5, 1e-6);  // a new stream starts facing the head's way
}

TEST(ProceduralPose, BadOptionsAreErrors) {
  ProceduralPoseOptions o;
  o.chain_shares = {0.2, 0.2, 0.2, 0.2, 0.1};
  EXPECT_THROW(ProceduralPoseModel{o}, Error);
  o = {};
  o.yaw_time_constant_s = 0;
  EXPECT_THROW(ProceduralPoseModel{o}, Error);
  o = {};
  o.fps = -60;
  EXPECT_THROW(ProceduralPoseModel{o}, Error);
  o = {};
  o.max_knee_bend = -1;
  EXPECT_THROW(ProceduralPoseModel{o}, Error);
}

}  // namespace
}  // namespace ap
