// Calibration with known answers: SMPL-22's size from smpl22.md's rest joints, stature to
// head height, device offsets (HMD eyes -> head joint, OpenXR grip -> SMPL wrist axes), a T-pose
// capture scaling the input to SMPL size, the body scaled back, and the JSON config.
#include <gtest/gtest.h>

#include <fstream>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/calibration.h"
#include "runtime/coords.h"

namespace ap {
namespace {

TEST(Calibration, Smpl22SizeFromTheRestJointsWithTheFloorAtTheFeet) {
  const BodySize s = Smpl22Size();
  // smpl22.md: head y 0.352572, feet y -1.143690 (left, the lower) and -1.142983.
  EXPECT_NEAR(s.head_height, 0.352572 + 1.143690, 1e-5);
  // Wrists (0.681284, 0.222165, -0.043545) and (-0.684196, 0.219560, -0.046679).
  EXPECT_NEAR(s.wrist_span,
              std::sqrt(1.36548 * 1.36548 + 0.002605 * 0.002605 + 0.003134 * 0.003134), 1e-5);
}

TEST(Calibration, StatureAndArmSpanToHeadHeightAndWristSpan) {
  const BodySize s = UserSizeFromStature(1.80, 1.85);
  EXPECT_NEAR(s.head_height, 0.936 * 1.80 - 0.07, 1e-12);
  EXPECT_NEAR(s.wrist_span, 1.85 - 2 * 0.108 * 1.80, 1e-12);
  EXPECT_EQ(UserSizeFromStature(1.70, 0).wrist_span, 0.0);  // unknown: arms scale with height
  Calibration c;
  c.user = UserSizeFromStature(1.70, 0);
  EXPECT_EQ(c.ArmFactor(), 1.0);
  EXPECT_THROW(UserSizeFromStature(0.2, 0), Error);
  EXPECT_THROW(UserSizeFromStature(1.7, 9.0), Error);
}

TEST(Calibration, HeadJointSitsBelowAndBehindTheEyesInTheHmdFrame) {
  Calibration c;
  TrackerFrame f;
  f.trackers[0].position = Vec3(0.0, 1.70, 0.0);  // looking along +Z
  TrackerFrame j = c.DevicesToJoints(f);
  EXPECT_LT((j.trackers[0].position - Vec3(0.0, 1.63, -0.09)).norm(), 1e-12);
  // Turned to look along +X: "behind" is now -X.
  f.trackers[0].rotation = Quat(AxisRotation(1, kPi / 2));
  j = c.DevicesToJoints(f);
  EXPECT_LT((j.trackers[0].position - Vec3(-0.09, 1.63, 0.0)).norm(), 1e-12);
  EXPECT_TRUE(j.trackers[0].rotation.isApprox(f.trackers[0].rotation, 1e-12));
}

TEST(Calibration, TrackedHandsInATPoseGiveSmplsRestWrists) {
  // The XRHand wrist frame in OpenXR (user facing -Z, left along -X): -Z towards the fingers, +Y
  // out of the back of the hand. T-pose, palms down: the left fingers point along -X, the right
  // ones along +X, the backs of the hands up.
  const auto hand = [](const Vec3& fingers) {
    Mat3 m;
    m.col(2) = -fingers;
    m.col(1) = Vec3(0, 1, 0);
    m.col(0) = m.col(1).cross(m.col(2));
    return ConvertRotation(Coords::kOpenXr, Quat(m));
  };
  TrackerFrame f;
  f.trackers[1] = {Vec3(0.7, 1.4, 0), hand(Vec3(-1, 0, 0)), true};
  f.trackers[2] = {Vec3(-0.7, 1.4, 0), hand(Vec3(1, 0, 0)), true};
  const TrackerFrame j = Calibration::XrHands().DevicesToJoints(f);
  for (int i = 1; i <= 2; ++i) {
    EXPECT_LT(j.trackers[i].rotation.angularDistance(Quat::Identity()), 1e-9) << i;
    EXPECT_EQ(j.trackers[i].position, f.trackers[i].position) << i;
  }
  // The head keeps the headset's offsets.
  EXPECT_EQ(Calibration::XrHands().devices[0].offset, Calibration{}.devices[0].offset);
}

TEST(Calibration, JointsToDevicesUndoesDevicesToJoints) {
  Calibration c;  // the default XR devices: offsets and turned grips on every tracker
  TrackerFrame joints;
  joints.time = 1.5;
  joints.trackers[0] = {Vec3(0.1, 1.6, 0.2), Quat(AxisRotation(1, 0.7)), true};
  joints.trackers[1] = {Vec3(0.5, 1.2, 0.3), Quat(AxisRotation(0, -1.1)), true};
  joints.trackers[2] = {Vec3(-0.4, 1.0, 0.1), Quat(AxisRotation(2, 2.0)), true};
  joints.trackers[3].valid = false;  // a lost tracker passes through
  joints.trackers[3].position = Vec3(9, 9, 9);
  const TrackerFrame devices = c.JointsToDevices(joints);
  // The devices are elsewhere: the head 9 cm in front of the head joint, the grips turned.
  EXPECT_GT((devices.trackers[0].position - joints.trackers[0].position).norm(), 0.05);
  EXPECT_GT(devices.trackers[1].rotation.angularDistance(joints.trackers[1].rotation), 0.5);
  const TrackerFrame back = c.DevicesToJoints(devices);
  EXPECT_EQ(back.time, 1.5);
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT((back.trackers[i].position - joints.trackers[i].position).norm(), 1e-12) << i;
    EXPECT_LT(back.trackers[i].rotation.angularDistance(joints.trackers[i].rotation), 1e-9) << i;
  }
  EXPECT_FALSE(back.trackers[3].valid);
  EXPECT_EQ(back.trackers[3].position, Vec3(9, 9, 9));
}

TEST(Calibration, GripInTheNeutralHoldGivesAnatomicalWristAxes) {
  // Forearms level and forward, palms facing in, fists closed: the OpenXR grip frame has +X to
  // the user's right, -Z (towards the thumb) up, so +Y points back: Rx(+90deg) in OpenXR,
  // which is Rx(-90deg) in the project frame (OpenXR's frame turned half about +Y).
  Calibration c;
  TrackerFrame f;
  const Quat grip(AxisRotation(0, -kPi / 2));
  // The premise in the project frame, whose conversion negates the device's x and z axes: the
  // grip's +X (converted -X) is the user's right (-X here), its -Z (converted +Z) is up.
  ASSERT_LT((grip * Vec3(-1, 0, 0) - Vec3(-1, 0, 0)).norm(), 1e-12);
  ASSERT_LT((grip * Vec3(0, 0, 1) - Vec3(0, 1, 0)).norm(), 1e-12);
  f.trackers[1].position = Vec3(0.2, 1.1, 0.4);
  f.trackers[2].position = Vec3(-0.2, 1.1, 0.4);
  f.trackers[1].rotation = f.trackers[2].rotation = grip;
  const TrackerFrame j = c.DevicesToJoints(f);
  const Mat3 L = j.trackers[1].rotation.toRotationMatrix();
  const Mat3 R = j.trackers[2].rotation.toRotationMatrix();
  // SMPL's wrist frames at rest: fingers along +X (left) / -X (right), palm down (-Y), thumb +Z.
  EXPECT_LT((L * Vec3(1, 0, 0) - Vec3(0, 0, 1)).norm(), 1e-9);    // fingers forward
  EXPECT_LT((L * Vec3(0, 0, 1) - Vec3(0, 1, 0)).norm(), 1e-9);    // thumb up
  EXPECT_LT((L * Vec3(0, -1, 0) - Vec3(-1, 0, 0)).norm(), 1e-9);  // palm to the body's right
  EXPECT_LT((R * Vec3(-1, 0, 0) - Vec3(0, 0, 1)).norm(), 1e-9);
  EXPECT_LT((R * Vec3(0, 0, 1) - Vec3(0, 1, 0)).norm(), 1e-9);
  EXPECT_LT((R * Vec3(0, -1, 0) - Vec3(1, 0, 0)).norm(), 1e-9);  // palm to the body's left
  // The wrists lie 0.10 m behind the grips, towards the elbows.
  EXPECT_LT((j.trackers[1].position - Vec3(0.2, 1.1, 0.3)).norm(), 1e-9);
  EXPECT_LT((j.trackers[2].position - Vec3(-0.2, 1.1, 0.3)).norm(), 1e-9);
}

TEST(Calibration, LostTrackersPassThrough) {
  Calibration c;
  c.user.head_height = 2 * Smpl22Size().head_height;
  TrackerFrame f;
  f.trackers[1].valid = false;
  f.trackers[1].position = Vec3(1, 2, 3);
  const TrackerFrame j = c.DevicesToJoints(f);
  EXPECT_FALSE(j.trackers[1].valid);
  EXPECT_EQ(j.trackers[1].position, Vec3(1, 2, 3));
}

// Device poses of a T-pose of SMPL's rest body scaled by `scale` with the arms `arm` times
// longer from the shoulders, standing on the floor at y = floor, facing +Z.
std::vector<TrackerFrame> TPoseDevices(const Calibration& c, double scale, double arm, double floor,
                                       Vec3* head, double* span) {
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const double feet = std::min(rest[10].y(), rest[11].y());
  auto at = [&](int j) -> Vec3 {
    return Vec3(rest[j].x(), rest[j].y() - feet, rest[j].z()) * scale;
  };
  Vec3 joints[3] = {at(15), at(20), at(21)};
  for (int i = 1; i <= 2; ++i) {
    const Vec3 shoulder = at(i == 1 ? 16 : 17);
    joints[i] = shoulder + (joints[i] - shoulder) * arm;
  }
  *head = joints[0] + Vec3(0, floor, 0);
  *span = (joints[1] - joints[2]).norm();
  std::vector<TrackerFrame> frames;
  for (int k = 0; k < 5; ++k) {
    TrackerFrame f;
    f.time = k / 60.0;
    for (int i = 0; i < 3; ++i) {
      // Joint rotations are identity in the T-pose; invert the device offsets.
      const DeviceToJoint& d = c.devices[i];
      f.trackers[i].rotation = d.rotation.conjugate();
      f.trackers[i].position = joints[i] + Vec3(0, floor, 0) - d.offset;
      f.trackers[i].position += Vec3(0.001 * (k - 2), 0, 0);  // a little sway
    }
    frames.push_back(f);
  }
  return frames;
}

TEST(Calibration, TPoseCaptureScalesTheUserToSmplSize) {
  Calibration c;
  c.floor_height = -0.25;  // e.g. a LOCAL space whose origin is not on the floor
  Vec3 head;
  double span = 0;
  std::vector<TrackerFrame> frames = TPoseDevices(c, 1.12, 1.06, c.floor_height, &head, &span);
  frames[2].trackers[1].valid = false;  // a frame with a lost hand is skipped
  CalibrateFromTPose(frames, &c);
  const BodySize smpl = Smpl22Size();
  EXPECT_NEAR(c.user.head_height, 1.12 * smpl.head_height, 1e-9);
  EXPECT_NEAR(c.user.wrist_span, span, 1e-9);
  EXPECT_NEAR(c.BodyScale(), 1.12, 1e-9);
  // Fed through the calibration, the T-pose is SMPL's: head height and wrist span.
  const TrackerFrame m = c.Apply(frames[0]);
  EXPECT_NEAR(m.trackers[0].position.y(), smpl.head_height, 1e-9);
  EXPECT_NEAR((m.trackers[1].position - m.trackers[2].position).norm(), smpl.wrist_span, 1e-9);
  const TrackerFrame m2 = c.Apply(frames[2]);  // the frame without sway
  // And a body of SMPL size comes back at the user's.
  BodyPose b;
  b.position.fill(Vec3::Zero());
  b.position[15] = m2.trackers[0].position;
  b.root_translation = Vec3(0.1, 0.2, 0.3);
  const BodyPose u = c.ToUser(b);
  EXPECT_NEAR(u.position[15].y(), head.y(), 1e-9);
  EXPECT_NEAR(u.position[15].x(), head.x(), 1e-9);
  EXPECT_LT((u.root_translation - (Vec3(0.1, 0.2, 0.3) * 1.12 + Vec3(0, -0.25, 0))).norm(), 1e-12);
}

TEST(Calibration, TPoseCaptureRejectsWhatIsNotOne) {
  Calibration c;
  Vec3 head;
  double span = 0;
  std::vector<TrackerFrame> frames = TPoseDevices(c, 1.0, 1.0, 0.0, &head, &span);
  for (TrackerFrame& f : frames) f.trackers[0].valid = false;
  EXPECT_THROW(CalibrateFromTPose(frames, &c), Error);
  frames = TPoseDevices(c, 1.0, 0.0, 0.0, &head, &span);  // hands together at the chest
  EXPECT_THROW(CalibrateFromTPose(frames, &c), Error);
}

// A T-pose with the palms down is SMPL's rest pose: whatever the hold of the controllers and
// the headset, the calibrated head and wrists come out as the body's yaw alone (identity when
// the body faces +Z), and a wrist turned in the joint's frame comes out turned the same way.
TEST(Calibration, TPoseWithPalmsDownGivesIdentityWristsWhateverTheHold) {
  for (const double yaw_deg : {0.0, 35.0, -120.0}) {
    const Mat3 yaw = Eigen::AngleAxisd(Deg2Rad(yaw_deg), Vec3::UnitY()).toRotationMatrix();
    Calibration truth;  // how this user really holds the devices
    truth.devices[0].rotation = Quat(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
    truth.devices[1].rotation = Quat(Eigen::AngleAxisd(1.9, Vec3(-1, 0.5, 2).normalized()));
    truth.devices[2].rotation = Quat(Eigen::AngleAxisd(2.4, Vec3(0.2, -1, 0.7).normalized()));
    std::vector<TrackerFrame> frames;
    const std::vector<Vec3> rest = Smpl22().RestPositions();
    for (int k = 0; k < 4; ++k) {
      TrackerFrame f;
      f.time = k / 60.0;
      for (int i = 0; i < 3; ++i) {
        const int joint = i == 0 ? 15 : 19 + i;
        // Joint rotation = yaw (rest pose, turned); device = joint * offset^-1.
        const Mat3 wobble = Eigen::AngleAxisd(0.01 * (k - 1.5), Vec3::UnitZ()).toRotationMatrix();
        f.trackers[i].rotation = Quat(yaw * wobble) * truth.devices[i].rotation.conjugate();
        f.trackers[i].position = yaw * (rest[joint] + Vec3(0, 1.2, 0));
      }
      frames.push_back(f);
    }
    Calibration c;  // starts from the default hold, which is wrong for this user
    CalibrateOrientationsFromTPose(frames, &c);
    const TrackerFrame m = c.DevicesToJoints(frames[1]);
    for (int i = 0; i < 3; ++i) {
      const Mat3 got = m.trackers[i].rotation.toRotationMatrix();
      const Mat3 want = yaw * Eigen::AngleAxisd(-0.005, Vec3::UnitZ()).toRotationMatrix();
      EXPECT_LT(Rad2Deg(MatrixToAxisAngle(Mat3(got.transpose() * want)).norm()), 0.01)
          << "tracker " << i << " yaw " << yaw_deg;
    }
    // A wrist flexed by 40 deg about SMPL's +Z in its own frame is seen flexed.
    TrackerFrame bent = frames[0];
    const Mat3 flex = Eigen::AngleAxisd(Deg2Rad(40), Vec3::UnitZ()).toRotationMatrix();
    bent.trackers[1].rotation = Quat(yaw * flex) * truth.devices[1].rotation.conjugate();
    const Mat3 wrist = c.DevicesToJoints(bent).trackers[1].rotation.toRotationMatrix();
    EXPECT_LT(Rad2Deg(MatrixToAxisAngle(Mat3(wrist.transpose() * yaw * flex)).norm()), 0.5);
  }
  Calibration c;
  std::vector<TrackerFrame> none(2);
  for (TrackerFrame& f : none) f.trackers[1].valid = false;  // a hand lost in every frame
  EXPECT_THROW(CalibrateOrientationsFromTPose(none, &c), Error);
  std::vector<TrackerFrame> together(2);  // every device at one point: no wrist line
  EXPECT_THROW(CalibrateOrientationsFromTPose(together, &c), Error);
}

// A hip tracker strapped on at any angle, 12 cm in front of the pelvis joint: the T-pose
// capture of a 1.15x user measures its rotation and offset, so the calibrated tracker gives the
// pelvis joint's pose (the body's yaw, the joint's position) in the T-pose and the same turn
// when the hips turn. Three-tracker captures leave it alone; a lost hip tracker or one far from
// the hips fails and keeps the calibration.
TEST(Calibration, TPoseCaptureMeasuresTheHipTracker) {
  const double scale = 1.15;
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const double y0 = rest[15].y() - Smpl22Size().head_height;                  // SMPL's floor
  const Quat mount(Eigen::AngleAxisd(2.1, Vec3(0.3, -1, 0.4).normalized()));  // joint = dev * mount
  for (const double yaw_deg : {0.0, -70.0}) {
    const Mat3 yaw = Eigen::AngleAxisd(Deg2Rad(yaw_deg), Vec3::UnitY()).toRotationMatrix();
    const auto user = [&](int j) { return Vec3(yaw * (scale * (rest[j] - Vec3(0, y0, 0)))); };
    std::vector<TrackerFrame> frames(5);
    for (int k = 0; k < 5; ++k) {
      TrackerFrame& f = frames[k];
      f.time = k / 60.0;
      const int joints[3] = {15, 20, 21};
      for (int i = 0; i < 3; ++i) {
        f.trackers[i].position = user(joints[i]);
        f.trackers[i].rotation = Quat(yaw);
      }
      f.trackers[3].position = user(0) + yaw * Vec3(0, 0.03, 0.12);
      f.trackers[3].rotation = Quat(yaw) * mount.conjugate();
    }
    Calibration c = Calibration::JointPoses();
    CalibrateFromTPoseCapture(frames, &c, 4);
    EXPECT_NEAR(c.BodyScale(), scale, 1e-9);
    const TrackerSample p = c.DevicesToJoints(frames[2]).trackers[3];
    EXPECT_LT((p.position - user(0)).norm(), 1e-9) << "yaw " << yaw_deg;
    EXPECT_LT(p.rotation.angularDistance(Quat(yaw)), 1e-9);
    // The hips turn 30 deg about their own vertical: the calibrated joint turns with them and
    // stays where the joint is.
    const Quat turn(Eigen::AngleAxisd(Deg2Rad(30), Vec3::UnitY()));
    TrackerFrame turned = frames[2];
    const Vec3 joint = user(0);
    turned.trackers[3].rotation = turn * Quat(yaw) * mount.conjugate();
    turned.trackers[3].position = joint + turn * (yaw * Vec3(0, 0.03, 0.12));
    const TrackerSample t = c.DevicesToJoints(turned).trackers[3];
    EXPECT_LT((t.position - joint).norm(), 1e-9);
    EXPECT_LT(t.rotation.angularDistance(turn * Quat(yaw)), 1e-9);
    // Three trackers: the hip tracker's calibration is not touched.
    Calibration three = Calibration::JointPoses();
    CalibrateFromTPoseCapture(frames, &three);
    EXPECT_EQ(three.devices[3].offset, Vec3::Zero());
    // Lost in every frame, or worn a metre from the hips: an error, the calibration kept.
    std::vector<TrackerFrame> bad = frames;
    for (TrackerFrame& f : bad) f.trackers[3].valid = false;
    Calibration kept = c;
    try {
      CalibrateFromTPoseCapture(bad, &kept, 4);
      ADD_FAILURE() << "a capture without the hip tracker succeeded";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("pelvis tracker"), std::string::npos) << e.what();
    }
    for (TrackerFrame& f : bad) {
      f.trackers[3].valid = true;
      f.trackers[3].position += Vec3(0, 0, 1.0);
    }
    try {
      CalibrateFromTPoseCapture(bad, &kept, 4);
      ADD_FAILURE() << "a hip tracker a metre away was taken";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("worn at the hips"), std::string::npos) << e.what();
    }
    EXPECT_EQ(kept.devices[3].offset, c.devices[3].offset);
  }
}

TEST(Calibration, UnknownSizeMeansNoScaling) {
  Calibration c;
  EXPECT_EQ(c.BodyScale(), 1.0);
  EXPECT_EQ(c.ArmFactor(), 1.0);
  TrackerFrame f;
  f.trackers[1].position = Vec3(0.5, 1.2, 0.3);
  EXPECT_EQ(c.JointsToModel(f).trackers[1].position, Vec3(0.5, 1.2, 0.3));
}

TEST(Calibration, TheConfigFileHoldsTheDefaults) {
  const Calibration file = LoadCalibration(AP_SOURCE_DIR "/configs/calibration.json");
  const Calibration defaults;
  for (int i = 0; i < 4; ++i) {
    EXPECT_LT((file.devices[i].offset - defaults.devices[i].offset).norm(), 1e-9) << i;
    EXPECT_GT(std::abs(file.devices[i].rotation.dot(defaults.devices[i].rotation)), 1 - 1e-9) << i;
  }
  EXPECT_EQ(file.user.head_height, 0.0);
  EXPECT_EQ(file.floor_height, 0.0);
}

TEST(Calibration, ConfigParsingSaysWhatIsWrong) {
  const Calibration c = ParseCalibration(
      R"({"version":1,"stature_m":1.8,"arm_span_m":1.85,"floor_height_m":0.1,
          "devices":{"head":{"offset_m":[0,-0.08,-0.1]},"left":{"rotation_wxyz":[2,0,0,0]}},
          "_comment":"ignored"})",
      "test");
  EXPECT_NEAR(c.user.head_height, 0.936 * 1.8 - 0.07, 1e-12);
  EXPECT_NEAR(c.floor_height, 0.1, 1e-12);
  EXPECT_EQ(c.devices[0].offset, Vec3(0, -0.08, -0.1));
  EXPECT_TRUE(c.devices[1].rotation.isApprox(Quat::Identity()));
  EXPECT_LT((c.devices[2].offset - Vec3(0.1, 0, 0)).norm(), 1e-12);  // default kept
  const char* bad[] = {
      R"({"version":2})",
      R"({"stature_m":1.8})",
      R"({"version":1,"stature":1.8})",
      R"({"version":1,"stature_m":-1})",
      R"({"version":1,"stature_m":1e308})",
      R"({"version":1,"floor_height_m":1e308})",
      R"({"version":1,"devices":{"head":{"offset_m":[0,5,0]}}})",
      R"({"version":1,"arm_span_m":1.8})",
      R"({"version":1,"devices":{"hand":{}}})",
      R"({"version":1,"devices":{"head":{"offset_m":[0,1]}}})",
      R"({"version":1,"devices":{"left":{"rotation_wxyz":[0,0,0,0]}}})",
      R"([1,2])",
      R"({"version":1,)",
  };
  for (const char* b : bad) {
    try {
      ParseCalibration(b, "cal.json");
      ADD_FAILURE() << "accepted " << b;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("cal.json"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(LoadCalibration("/nonexistent/cal.json"), Error);
}

}  // namespace
}  // namespace ap
