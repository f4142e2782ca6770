// The pose pipeline with a stand-in model: head placement, IK onto the wrists, resampling from
// any input rate, and every kind of bad input (NaN, non-unit quaternions, time going backwards,
// lost tracking with hold and ease-back, long gaps), and the output filter.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/calibration.h"
#include "runtime/features.h"
#include "runtime/pose_engine.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

// Predicts the rest pose with the elbows bent a little; records what it was given.
class RestModel : public FrameModel {
 public:
  int num_trackers() const override { return 3; }
  void Reset() override { ++resets; }
  void Push(const float* features, float* out) override {
    last_features.assign(features, features + 54);
    std::array<Mat3, J> local;
    local.fill(Mat3::Identity());
    local[18] = AxisRotation(1, -0.5);
    local[19] = AxisRotation(1, 0.5);
    PoseTargets(local.data(), out);
    ++pushes;
  }
  int resets = 0, pushes = 0;
  std::vector<float> last_features;
};

TrackerFrame RestTrackers(double t, const Vec3& shift = Vec3::Zero()) {
  const auto rest = Smpl22().RestPositions();
  TrackerFrame f;
  f.time = t;
  const int joints[3] = {15, 20, 21};
  for (int i = 0; i < 3; ++i) f.trackers[i].position = rest[joints[i]] + shift;
  return f;
}

TEST(PoseEngine, PutsTheHeadOnTheTrackerAndTheWristsOnTheirs) {
  auto model = std::make_unique<RestModel>();
  PoseEngine engine(std::move(model));
  TrackerFrame f = RestTrackers(0.0, Vec3(0.3, 1.2, -0.4));
  f.trackers[1].position += Vec3(-0.05, 0.02, 0.1);  // left wrist a bit in front
  ASSERT_EQ(engine.Push(f), 1);
  const BodyPose& b = engine.pose();
  EXPECT_LT((b.position[15] - f.trackers[0].position).norm(), 1e-9);
  EXPECT_LT((b.position[20] - f.trackers[1].position).norm(), 1e-6);
  EXPECT_LT((b.position[21] - f.trackers[2].position).norm(), 1e-6);
  for (const auto& p : b.position) EXPECT_TRUE(p.allFinite());
}

// A model that also regresses the pelvis position relative to the head (135 outputs).
class TranslationModel : public RestModel {
 public:
  int output_dim() const override { return 135; }
  void Push(const float* features, float* out) override {
    RestModel::Push(features, out);
    out[132] = 0.1f, out[133] = -0.6f, out[134] = 0.05f;
  }
};

TEST(PoseEngine, AModelsOwnPelvisPositionPlacesTheBody) {
  EngineOptions o;
  o.ik = false;
  PoseEngine engine(std::make_unique<TranslationModel>(), o);
  const TrackerFrame f = RestTrackers(0.0, Vec3(0.3, 1.2, -0.4));
  ASSERT_EQ(engine.Push(f), 1);
  const Vec3 want = f.trackers[0].position + Vec3(0.1f, -0.6f, 0.05f);
  EXPECT_LT((engine.pose().position[0] - want).norm(), 1e-6);
  // The head is then where the pose puts it, not on the tracker (the rest head is 0.6+ m up).
  EXPECT_GT((engine.pose().position[15] - f.trackers[0].position).norm(), 0.01);
}

// A model that also says whether the feet stand (134 outputs: two contact logits).
class ContactModel : public RestModel {
 public:
  explicit ContactModel(float logit) : logit_(logit) {}
  int output_dim() const override { return 134; }
  void Push(const float* features, float* out) override {
    RestModel::Push(features, out);
    out[132] = out[133] = logit_;
  }

 private:
  float logit_;
};

// The body glides along +x at 0.6 m/s (too fast for the speed rule of the foot planting) with
// its feet on the floor: a model that says the feet stand holds them where they landed, one that
// says they are lifted, and one without contacts, let them slide with the body.
TEST(PoseEngine, AModelsFootContactsPlantTheFeet) {
  EngineOptions o;
  o.floor_ik = o.foot_plant = true;
  o.floor_y = Smpl22().RestPositions()[smpl::kLeftFoot].y() - kSmplFootContact;
  o.plant_follow_s = 0;  // held where they landed
  const auto left_foot_travel = [&](std::unique_ptr<FrameModel> model) {
    PoseEngine engine(std::move(model), o);
    Vec3 first = Vec3::Zero();
    for (int f = 0; f < 6; ++f) {
      EXPECT_EQ(engine.Push(RestTrackers(f / 60.0, Vec3(0.01 * f, 0, 0))), 1);
      if (f == 0) first = engine.pose().position[smpl::kLeftFoot];
    }
    return (engine.pose().position[smpl::kLeftFoot] - first).norm();
  };
  EXPECT_LT(left_foot_travel(std::make_unique<ContactModel>(8.f)), 1e-6);
  EXPECT_NEAR(left_foot_travel(std::make_unique<ContactModel>(-8.f)), 0.05, 1e-6);
  EXPECT_NEAR(left_foot_travel(std::make_unique<RestModel>()), 0.05, 1e-6);
}

// A four-input stand-in (head, wrists, pelvis): the rest pose as RestModel predicts it.
class FourInputModel : public RestModel {
 public:
  int num_trackers() const override { return 4; }
};

// Trackers of a body 5 cm behind its rest pelvis, turned 20 degrees, under a rest head.
TrackerFrame FourTrackers(double t, const Vec3& shift) {
  TrackerFrame f = RestTrackers(t, shift);
  f.trackers[3].position = Smpl22().RestPositions()[0] + shift + Vec3(0, 0.01, -0.05);
  f.trackers[3].rotation = Quat(Eigen::AngleAxisd(0.35, Vec3::UnitY()));
  return f;
}

// With a pelvis tracker the body stands on it: the pelvis at the tracked pelvis (to within what
// the spine's length allows) with its orientation, the head still exactly on the head tracker.
// --pelvis off hangs the body under the head as with three inputs. A lost pelvis tracker hands
// the placement back to the head gradually, and a returning one takes it again.
TEST(PoseEngine, APelvisTrackerPlacesTheBody) {
  const Vec3 shift(0.3, 0.0, -0.4);
  for (bool pin : {true, false}) {
    EngineOptions o;
    o.pelvis_ik = pin;
    PoseEngine engine(std::make_unique<FourInputModel>(), o);
    const TrackerFrame f = FourTrackers(0.0, shift);
    ASSERT_EQ(engine.Push(f), 1);
    const BodyPose& b = engine.pose();
    EXPECT_LT((b.position[15] - f.trackers[0].position).norm(), 1e-9);
    const double off = (b.position[0] - f.trackers[3].position).norm();
    if (pin) {
      EXPECT_LT(off, 0.01);
      EXPECT_LT((b.global[0] - f.trackers[3].rotation.toRotationMatrix()).cwiseAbs().maxCoeff(),
                1e-9);
    } else {
      EXPECT_GT(off, 0.04);
    }
  }
  EngineOptions o;
  o.ease_s = 0.25;
  PoseEngine engine(std::make_unique<FourInputModel>(), o);
  int k = 0;
  for (; k < 5; ++k) engine.Push(FourTrackers(k / 60.0, shift));
  const Vec3 pinned = engine.pose().position[0];
  Vec3 last = pinned;
  for (int i = 0; i < 20; ++i, ++k) {  // the pelvis tracker lost: back under the head, gradually
    TrackerFrame f = FourTrackers(k / 60.0, shift);
    f.trackers[3].valid = false;
    engine.Push(f);
    EXPECT_LT((engine.pose().position[0] - last).norm(), 0.06 / 14) << "frame " << i;
    EXPECT_LT((engine.pose().position[15] - f.trackers[0].position).norm(), 1e-9);
    last = engine.pose().position[0];
  }
  EXPECT_GT((last - pinned).norm(), 0.04);  // under the head now
  for (int i = 0; i < 20; ++i, ++k) engine.Push(FourTrackers(k / 60.0, shift));
  EXPECT_LT((engine.pose().position[0] - pinned).norm(), 1e-9);  // and back on the tracker
}

TEST(PoseEngine, WithoutIkTheArmsAreTheModels) {
  EngineOptions o;
  o.ik = false;
  PoseEngine engine(std::make_unique<RestModel>(), o);
  const TrackerFrame f = RestTrackers(0.0);
  engine.Push(f);
  // The model bends the elbows, so the wrists miss the (straight-arm) trackers.
  EXPECT_GT((engine.pose().position[20] - f.trackers[1].position).norm(), 0.05);
}

TEST(PoseEngine, ResamplesAnyInputRateToTheModelRate) {
  for (double rate : {72.0, 90.0, 120.0, 30.0}) {
    PoseEngine engine(std::make_unique<RestModel>());
    std::vector<double> times;
    for (int i = 0; i <= static_cast<int>(rate); ++i) {  // one second
      engine.Push(RestTrackers(i / rate, Vec3(i / rate, 0, 0)));
      for (const auto& b : engine.produced()) times.push_back(b.time);
    }
    ASSERT_EQ(times.size(), 61u) << rate;
    for (std::size_t k = 0; k < times.size(); ++k)
      EXPECT_NEAR(times[k], static_cast<double>(k) / 60.0, 1e-9);
    // Interpolated positions: the head moves 1 m/s, so x at a model frame equals its time.
    EXPECT_NEAR(engine.pose().position[15].x() - Smpl22().RestPositions()[15].x(), 1.0, 1e-9);
  }
}

TEST(PoseEngine, FeaturesSeeModelRateVelocities) {
  auto model = std::make_unique<RestModel>();
  RestModel* m = model.get();
  PoseEngine engine(std::move(model));
  engine.Push(RestTrackers(0.0));
  EXPECT_FLOAT_EQ(m->last_features[45], 0.0f);  // first frame: zero velocity
  engine.Push(RestTrackers(1.0 / 60, Vec3(0.06, 0, 0)));
  EXPECT_NEAR(m->last_features[45], 0.06, 1e-6);  // head x velocity per model frame
}

TEST(PoseEngine, BadQuaternionsAndPositionsAreHeldNotCrashedOn) {
  PoseEngine engine(std::make_unique<RestModel>());
  engine.Push(RestTrackers(0.0));
  const Vec3 head0 = engine.pose().position[15];
  TrackerFrame f = RestTrackers(1.0 / 60, Vec3(0.1, 0, 0));
  f.trackers[0].rotation.coeffs() << std::numeric_limits<double>::quiet_NaN(), 0, 0, 1;
  f.trackers[1].position.x() = std::numeric_limits<double>::infinity();
  f.trackers[2].rotation.coeffs() << 0, 0, 0, 0;
  ASSERT_EQ(engine.Push(f), 1);
  for (const auto& p : engine.pose().position) EXPECT_TRUE(p.allFinite());
  EXPECT_LT((engine.pose().position[15] - head0).norm(), 1e-9);  // head held where it was
  EXPECT_FALSE(engine.pose().tracking);
  EXPECT_EQ(engine.stats().invalid_samples, 3);
  TrackerFrame g = RestTrackers(2.0 / 60);
  g.trackers[1].rotation.coeffs() *= 3.0;  // not unit length
  engine.Push(g);
  EXPECT_EQ(engine.stats().renormalised, 1);
}

TEST(PoseEngine, FarAwayPositionsAndHugeQuaternionsCountAsLost) {
  // Found by fuzz_pose_engine: a finite position of 1e300 or a quaternion whose norm overflows
  // made non-finite bodies. The far positions are lost samples; the quaternion is renormalised.
  EngineOptions o;
  o.floor_ik = true;
  PoseEngine engine(std::make_unique<RestModel>(), o);
  engine.Push(RestTrackers(0.0));
  TrackerFrame f = RestTrackers(1.0 / 60);
  f.trackers[0].position.y() = 1e300;
  f.trackers[1].position.x() = kMaxTrackerDistance * 1.01;
  f.trackers[2].rotation.coeffs() << 1e200, 1e200, 0, 0;
  ASSERT_EQ(engine.Push(f), 1);
  for (const auto& p : engine.pose().position) EXPECT_TRUE(p.allFinite());
  EXPECT_EQ(engine.stats().invalid_samples, 2);
  EXPECT_EQ(engine.stats().renormalised, 1);
  EXPECT_FALSE(engine.pose().tracking);
}

TEST(PoseEngine, TimestampsGoingBackwardsAreDropped) {
  PoseEngine engine(std::make_unique<RestModel>());
  engine.Push(RestTrackers(1.0));
  EXPECT_EQ(engine.Push(RestTrackers(0.5)), 0);
  EXPECT_EQ(engine.Push(RestTrackers(1.0)), 0);
  TrackerFrame nan_time = RestTrackers(std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(engine.Push(nan_time), 0);
  EXPECT_EQ(engine.stats().dropped_backwards, 2);
  EXPECT_EQ(engine.stats().dropped_bad_time, 1);
  EXPECT_EQ(engine.Push(RestTrackers(1.0 + 1.0 / 60)), 1);
}

// Timestamps that no clock gives (1e300 s, infinity, 1e20 s) are dropped and counted at once,
// before they can stall the engine or fill memory with filler frames; a clock that jumps far
// ahead or back (a stray frame, a restarted client) restarts the stream, so the frames after
// it are not all dropped as "backwards".
TEST(PoseEngine, AbsurdTimestampsAreDroppedAndClockJumpsRestart) {
  auto model = std::make_unique<RestModel>();
  RestModel* m = model.get();
  PoseEngine engine(std::move(model));
  EXPECT_EQ(engine.Push(RestTrackers(1e300)), 0);
  EXPECT_EQ(engine.Push(RestTrackers(-1e20)), 0);
  EXPECT_EQ(engine.Push(RestTrackers(std::numeric_limits<double>::infinity())), 0);
  EXPECT_EQ(engine.stats().dropped_bad_time, 3);
  EXPECT_EQ(m->pushes, 0);
  EXPECT_EQ(engine.Push(RestTrackers(5.0)), 1);
  EXPECT_EQ(engine.Push(RestTrackers(1e20)), 0);  // between frames: still dropped
  EXPECT_EQ(engine.stats().dropped_bad_time, 4);
  // A stray frame at t = 1e9 s, then the real clock again: two restarts, nothing lost after.
  EXPECT_EQ(engine.Push(RestTrackers(1e9)), 1);
  EXPECT_EQ(engine.Push(RestTrackers(5.0 + 1.0 / 60)), 1);
  EXPECT_EQ(engine.stats().resets, 2);
  for (int k = 2; k < 10; ++k) EXPECT_EQ(engine.Push(RestTrackers(5.0 + k / 60.0)), 1) << k;
  EXPECT_EQ(engine.stats().dropped_backwards, 0);
  EXPECT_EQ(m->pushes, 11);
}

TEST(PoseEngine, LostTrackingHoldsThenEasesBack) {
  EngineOptions o;
  o.ease_s = 0.25;
  PoseEngine engine(std::make_unique<RestModel>(), o);
  int k = 0;
  auto push = [&](const TrackerFrame& f) { engine.Push(f); };
  for (; k < 10; ++k) push(RestTrackers(k / 60.0));
  const Vec3 held = engine.pose().position[15];
  for (; k < 30; ++k) {  // head lost for a third of a second while the user walks away
    TrackerFrame f = RestTrackers(k / 60.0, Vec3(0.5, 0, 0));
    f.trackers[0].valid = false;
    push(f);
    EXPECT_LT((engine.pose().position[15] - held).norm(), 1e-9);
  }
  // Tracking returns 0.5 m away: the head eases over 0.25 s (15 frames), no jump.
  double last = held.x();
  for (int i = 0; i < 20; ++i, ++k) {
    push(RestTrackers(k / 60.0, Vec3(0.5, 0, 0)));
    const double x = engine.pose().position[15].x();
    EXPECT_LE(x - last, 0.5 / 14);  // at most one 15th of the jump per frame
    EXPECT_GE(x, last - 1e-12);
    last = x;
  }
  EXPECT_NEAR(last, held.x() + 0.5, 1e-9);
  EXPECT_TRUE(engine.pose().tracking);
}

TEST(PoseEngine, LongGapsRestartTheStream) {
  auto model = std::make_unique<RestModel>();
  RestModel* m = model.get();
  PoseEngine engine(std::move(model));
  engine.Push(RestTrackers(0.0));
  engine.Push(RestTrackers(10.0));  // 10 s later
  EXPECT_EQ(engine.stats().resets, 1);
  EXPECT_EQ(m->resets, 1);
  EXPECT_EQ(m->pushes, 2);  // no 600 filler frames
}

// A jittery model: the left hip swings by +-0.3 rad every other frame; it asks for a filter.
class JitteryModel : public RestModel {
 public:
  SmoothingParams smoothing() const override { return SmoothingParams::All({4, 0, 1}); }
  void Push(const float* features, float* out) override {
    std::array<Mat3, J> local;
    local.fill(Mat3::Identity());
    local[smpl::kLeftHip] = AxisRotation(0, pushes % 2 ? 0.3 : -0.3);
    PoseTargets(local.data(), out);
    ++pushes;
    (void)features;
  }
};

// The left hip's swing angle of the engine's latest body.
double HipAngle(const PoseEngine& e) {
  return Eigen::AngleAxisd(e.pose().local[smpl::kLeftHip]).angle();
}

TEST(PoseEngine, FiltersTheModelsOutputsWithItsOwnFilterUnlessTold) {
  auto run = [](std::optional<SmoothingParams> s, std::vector<double>* angles) {
    EngineOptions o;
    o.smoothing = s;
    PoseEngine e(std::make_unique<JitteryModel>(), o);
    for (int f = 0; f < 60; ++f) {
      e.Push(RestTrackers(f / 60.0));
      angles->push_back(HipAngle(e));
    }
    return e.smoothing();
  };
  std::vector<double> own, off, harder;
  EXPECT_EQ(SmoothingToString(run(std::nullopt, &own)), "4,0,1");
  EXPECT_EQ(SmoothingToString(run(SmoothingParams{}, &off)), "off");
  run(SmoothingParams::All({1, 0, 1}), &harder);
  EXPECT_NEAR(own[0], 0.3, 1e-6);  // the first frame passes through
  for (int f = 0; f < 60; ++f) EXPECT_NEAR(off[f], 0.3, 1e-6) << f;
  // Settled: the swing is damped, the more so the lower the cutoff.
  EXPECT_LT(own[59], 0.2);
  EXPECT_LT(harder[59], 0.5 * own[59]);
}

TEST(PoseEngine, ResetRestartsTheFilter) {
  PoseEngine e(std::make_unique<JitteryModel>());
  for (int f = 0; f < 30; ++f) e.Push(RestTrackers(f / 60.0));
  EXPECT_LT(HipAngle(e), 0.2);
  e.Reset();
  e.Push(RestTrackers(1.0));
  EXPECT_NEAR(HipAngle(e), 0.3, 1e-6);
}

// Device poses of a user 1.15 x SMPL's size standing on a floor at y = 0.3, holding the devices
// as Calibration{} assumes (its default offsets undone), arms moving (or still in a T-pose).
TrackerFrame UserDevices(double t, const Calibration& c, bool moving = true) {
  const auto rest = Smpl22().RestPositions();
  const double feet = std::min(rest[10].y(), rest[11].y());
  TrackerFrame f;
  f.time = t;
  const int joints[3] = {15, 20, 21};
  for (int i = 0; i < 3; ++i) {
    Vec3 joint = (rest[joints[i]] - Vec3(0, feet, 0)) * 1.15 + Vec3(0, 0.3, 0);
    if (i > 0 && moving) joint += Vec3(0, 0.1 * std::sin(3 * t), 0.15 * std::sin(2 * t + i));
    const Quat q = c.devices[i].rotation.conjugate();
    f.trackers[i].rotation = q;
    f.trackers[i].position = joint - (q * c.devices[i].rotation) * c.devices[i].offset;
  }
  return f;
}

// The calibration in the engine is the calibration around an uncalibrated engine: device poses
// -> Calibration::Apply -> an engine of SMPL size with its floor at 0 -> ToUser, floor IK too.
TEST(PoseEngine, ACalibrationMapsDevicesInAndTheBodyBack) {
  Calibration c;
  c.user.head_height = 1.15 * Smpl22Size().head_height;
  c.user.wrist_span = 1.10 * Smpl22Size().wrist_span;  // arms a little short for the height
  EngineOptions with;
  with.floor_ik = true;
  with.floor_y = 0.3;
  with.calibration = c;
  EngineOptions without;
  without.floor_ik = true;
  PoseEngine a(std::make_unique<RestModel>(), with), b(std::make_unique<RestModel>(), without);
  ASSERT_TRUE(a.calibration());
  EXPECT_EQ(a.calibration()->floor_height, 0.3);  // the engine's floor
  Calibration on_floor = c;
  on_floor.floor_height = 0.3;
  for (int k = 0; k < 30; ++k) {
    const TrackerFrame f = UserDevices(k / 60.0, c);
    ASSERT_EQ(a.Push(f), 1);
    ASSERT_EQ(b.Push(on_floor.Apply(f)), 1);
    const BodyPose want = on_floor.ToUser(b.pose());
    for (int j = 0; j < J; ++j) {
      EXPECT_LT((a.pose().position[j] - want.position[j]).norm(), 1e-9) << k << " " << j;
      EXPECT_LT((a.pose().local[j] - want.local[j]).norm(), 1e-9) << k << " " << j;
    }
  }
  // The tracked head joint is where the body's head is, at the user's size.
  const TrackerFrame last = c.DevicesToJoints(UserDevices(29 / 60.0, c));
  EXPECT_LT((a.pose().position[15] - last.trackers[0].position).norm(), 1e-9);
  // Lost samples are held in the model's frame, not re-calibrated.
  TrackerFrame lost = UserDevices(30 / 60.0, c);
  lost.trackers[1].valid = false;
  ASSERT_EQ(a.Push(lost), 1);
  EXPECT_FALSE(a.pose().tracking);
  for (const Vec3& p : a.pose().position) EXPECT_TRUE(p.allFinite());
  // Replacing it restarts the stream; a bad one is refused and changes nothing.
  Calibration bad = c;
  bad.devices[1].offset = Vec3(2, 0, 0);
  EXPECT_THROW(a.SetCalibration(bad), Error);
  bad = c;
  bad.user.head_height = std::nan("");
  EXPECT_THROW(a.SetCalibration(bad), Error);
  EXPECT_NEAR(a.calibration()->BodyScale(), 1.15, 1e-12);
  a.SetCalibration(std::nullopt);
  EXPECT_FALSE(a.calibration());
}

TEST(PoseEngine, TPoseCaptureMeasuresTheUserThenRestarts) {
  const Calibration devices;  // how the user holds them
  EngineOptions o;
  o.floor_y = 0.3;
  o.calibration = devices;
  PoseEngine e(std::make_unique<RestModel>(), o);
  EXPECT_EQ(e.tpose().state, PoseEngine::TPoseState::kNone);
  EXPECT_THROW(e.BeginTPoseCapture(0), Error);
  EXPECT_THROW(e.BeginTPoseCapture(61), Error);
  e.BeginTPoseCapture(0.1);
  int produced = 0, k = 0;
  for (; k < 6; ++k) {  // 0 .. 5/60 s: inside the capture (the arms are still in the T-pose)
    TrackerFrame f = UserDevices(0, devices, false);
    f.time = k / 60.0;
    produced += e.Push(f);
  }
  EXPECT_EQ(produced, 0);
  EXPECT_EQ(e.tpose().state, PoseEngine::TPoseState::kCapturing);
  EXPECT_EQ(e.tpose().frames, 6);
  TrackerFrame f = UserDevices(0, devices, false);
  f.time = k / 60.0;
  EXPECT_EQ(e.Push(f), 1);  // the capture ends; this frame starts the new stream
  ASSERT_EQ(e.tpose().state, PoseEngine::TPoseState::kDone) << e.tpose().message;
  EXPECT_NE(e.tpose().message.find("from 6 frames"), std::string::npos) << e.tpose().message;
  EXPECT_NEAR(e.calibration()->BodyScale(), 1.15, 1e-9);
  EXPECT_NEAR(e.calibration()->ArmFactor(), 1.0, 1e-6);  // the measured yaw: 1e-7
  const TrackerFrame joints = e.calibration()->DevicesToJoints(f);
  EXPECT_LT((e.pose().position[15] - joints.trackers[0].position).norm(), 1e-9);

  // A capture without both hands fails and keeps the calibration it had.
  e.BeginTPoseCapture(0.05);
  for (int i = 0; i < 5; ++i) {
    TrackerFrame g = UserDevices(0, devices, false);
    g.time = 1 + i / 60.0;
    g.trackers[2].valid = false;
    EXPECT_EQ(e.Push(g), i < 3 ? 0 : 1) << i;
  }
  EXPECT_EQ(e.tpose().state, PoseEngine::TPoseState::kFailed);
  EXPECT_NE(e.tpose().message.find("no frame with the head and both hands"), std::string::npos)
      << e.tpose().message;
  EXPECT_NEAR(e.calibration()->BodyScale(), 1.15, 1e-9);

  // Without a calibration the capture starts from the joint poses' (no device offsets).
  PoseEngine plain(std::make_unique<RestModel>());
  plain.BeginTPoseCapture(0.02);
  for (int i = 0; i < 3; ++i) plain.Push(RestTrackers(i / 60.0, Vec3(0, 1.3, 0)));
  ASSERT_EQ(plain.tpose().state, PoseEngine::TPoseState::kDone) << plain.tpose().message;
  EXPECT_NEAR(plain.calibration()->BodyScale(),
              (Smpl22().RestPositions()[15].y() + 1.3) / Smpl22Size().head_height, 1e-9);
  EXPECT_EQ(plain.calibration()->devices[1].offset, Vec3::Zero());
}

TEST(PoseEngine, RejectsABadSetup) {
  EXPECT_THROW(PoseEngine(nullptr), Error);
  EngineOptions o;
  o.model_fps = 0;
  EXPECT_THROW(PoseEngine(std::make_unique<RestModel>(), o), Error);
  for (double fps : {1e300, -5.0, 1e-300, std::numeric_limits<double>::quiet_NaN()}) {
    o.model_fps = fps;
    EXPECT_THROW(PoseEngine(std::make_unique<RestModel>(), o), Error) << fps;
  }
  EngineOptions floor;
  floor.floor_y = 1e300;
  EXPECT_THROW(PoseEngine(std::make_unique<RestModel>(), floor), Error);
  EngineOptions gap;
  gap.reset_gap_s = 1e9;
  EXPECT_THROW(PoseEngine(std::make_unique<RestModel>(), gap), Error);
  EngineOptions bad_filter;
  bad_filter.smoothing = SmoothingParams::All({-1, 0, 1});
  EXPECT_THROW(PoseEngine(std::make_unique<RestModel>(), bad_filter), Error);
}

}  // namespace
}  // namespace ap
