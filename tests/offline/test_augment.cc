// The speed, body-proportion and device augmentations (offline/augment.h) and the sampler
// switches that use them: the re-made windows equal the stored ones where they should, scale
// and resample what they say, and the device perturbations stay within their bounds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "offline/augment.h"
#include "offline/dataset.h"
#include "runtime/calibration.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

using test::RandomSmplMotion;
using test::TempDir;

constexpr int kN = 3, kD = 54;

struct Fixture {
  TempDir dir;
  std::shared_ptr<const Dataset> data;
  Fixture() {
    const std::string path = dir.path() + "/aug.apds";
    WriteDataset(path, DatasetInfo{}, {MakeSequence(RandomSmplMotion(120, 60, 5), "a", kN)});
    data = Dataset::Load(path);
  }
  const SequenceView& seq() const { return (*data)[0]; }
};

TEST(Augment, UnitBodyAtSpeedOneReproducesTheStoredWindow) {
  Fixture fx;
  const std::size_t T = 40, start = 17;
  std::vector<TrackerPose> poses((T + 1) * kN);
  std::vector<float> x(T * kD), y(T * kTargetDim);
  SynthesizeWindow(fx.seq(), start, 1.0, {}, kN, T, poses.data(), y.data());
  FeaturesFromPoses(poses.data(), T, kN, x.data());
  for (std::size_t i = 0; i < x.size(); ++i)
    ASSERT_NEAR(x[i], fx.seq().features[start * kD + i], 2e-5) << i;
  for (std::size_t i = 0; i < y.size(); ++i)
    ASSERT_NEAR(y[i], fx.seq().targets[start * kTargetDim + i], 2e-5) << i;
  // The stored features' own poses give them back too, the first window included.
  for (std::size_t s : {std::size_t{0}, start}) {
    PosesFromFeatures(fx.seq(), kN, s, T, poses.data());
    FeaturesFromPoses(poses.data(), T, kN, x.data());
    for (std::size_t i = 0; i < x.size(); ++i)
      ASSERT_NEAR(x[i], fx.seq().features[s * kD + i], 2e-5) << s << " " << i;
  }
}

TEST(Augment, SpeedResamplesTheClock) {
  Fixture fx;
  const std::size_t T = 20;
  std::vector<TrackerPose> poses((T + 1) * kN);
  std::vector<float> y(T * kTargetDim);
  // Speed 2 from time 4: frame f is stored frame 4 + 2 f.
  SynthesizeWindow(fx.seq(), 4, 2.0, {}, kN, T, poses.data(), y.data());
  for (std::size_t f = 0; f < T; ++f) {
    const std::size_t src = 4 + 2 * f;
    for (int k = 0; k < kTargetDim; ++k)
      ASSERT_NEAR(y[f * kTargetDim + k], fx.seq().targets[src * kTargetDim + k], 2e-5);
    for (int i = 0; i < kN; ++i)
      for (int c = 0; c < 3; ++c)
        ASSERT_NEAR(poses[(f + 1) * kN + i].position[c],
                    fx.seq().features[src * kD + 12 * kN + 3 * i + c], 2e-5);
  }
  // Speed 0.5: the odd frames lie halfway, the rotations slerped between the stored ones.
  SynthesizeWindow(fx.seq(), 10, 0.5, {}, kN, T, poses.data(), y.data());
  std::vector<Mat3> local(J);
  TargetsToLocalRotations(&y[3 * kTargetDim], local.data());  // time 11.5
  for (int j = 1; j < J; ++j) {
    const auto aa = [&](std::size_t f) {
      const float* p = fx.seq().local_aa + f * 66 + 3 * j;
      return AxisAngleToQuaternion(Vec3(p[0], p[1], p[2]));
    };
    const Mat3 want = QuaternionToMatrix(Slerp(aa(11), aa(12), 0.5));
    ASSERT_LT((local[j] - want).norm(), 1e-4) << j;
  }
  // A window past the sequence's end is refused, not read out of bounds.
  EXPECT_THROW(SynthesizeWindow(fx.seq(), 100, 2.0, {}, kN, T, poses.data(), y.data()), Error);
  EXPECT_THROW(SynthesizeWindow(fx.seq(), 0, 1.0, {}, kN, T, poses.data(), y.data()), Error);
}

TEST(Augment, ScaledSkeletonHasTheAskedProportions) {
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const auto dist = [](const std::vector<Vec3>& p, int a, int b) { return (p[a] - p[b]).norm(); };
  const std::vector<Vec3> tall = ScaledSmpl22({1.1, 1.0, 1.0}).RestPositions();
  EXPECT_NEAR(dist(tall, 15, 0), 1.1 * dist(rest, 15, 0), 1e-12);
  EXPECT_NEAR(dist(tall, 20, 21), 1.1 * dist(rest, 20, 21), 1e-12);
  const std::vector<Vec3> long_arms = ScaledSmpl22({1.0, 1.08, 0.95}).RestPositions();
  EXPECT_NEAR(dist(long_arms, 20, 16), 1.08 * dist(rest, 20, 16), 1e-12);  // wrist-shoulder
  EXPECT_NEAR(dist(long_arms, 12, 9), dist(rest, 12, 9), 1e-12);           // spine unchanged
  EXPECT_NEAR(dist(long_arms, 7, 1), 0.95 * dist(rest, 7, 1), 1e-12);      // ankle-hip
  // A 1.95 m person is bigger than SMPL, a 1.50 m one smaller, each by its head height.
  EXPECT_GT(StatureFactor(1.95), 1.05);
  EXPECT_LT(StatureFactor(1.50), 0.95);
  EXPECT_NEAR(StatureFactor(1.80) * Smpl22Size().head_height,
              UserSizeFromStature(1.80, 0).head_height, 1e-12);
}

// The sampler's switches: the body range scales every tracker position (heights are untouched
// by the yaw and horizontal shift), the targets stay those of the motion.
TEST(Augment, SamplerStatureRangeScalesTheTrackersNotTheTargets) {
  Fixture fx;
  const int T = 40;
  double lo = 1e9, hi = 0;
  for (std::uint64_t seed = 1; seed <= 24; ++seed) {
    SamplerOptions o;
    o.seed = seed;
    o.min_stature_m = 1.50;
    o.max_stature_m = 1.95;
    WindowSampler sampler(fx.data, {0}, o);
    std::vector<float> x(T * kD), y(T * kTargetDim);
    sampler.Sample(0, 1, T, x.data(), y.data());
    // Find the window's start from the targets (joints 1..21 are unchanged by the yaw).
    std::size_t start = 0;
    for (; start + T <= fx.seq().frames; ++start)
      if (std::equal(y.begin() + 6, y.begin() + kTargetDim,
                     fx.seq().targets + start * kTargetDim + 6,
                     [](float a, float b) { return std::abs(a - b) < 2e-5f; }))
        break;
    ASSERT_LE(start + T, fx.seq().frames) << "seed " << seed << ": targets not the motion's";
    for (int t = 0; t < T; ++t)
      for (int k = 6; k < kTargetDim; ++k)
        ASSERT_NEAR(y[t * kTargetDim + k], fx.seq().targets[(start + t) * kTargetDim + k], 2e-5);
    const double ratio = x[12 * kN + 1] / fx.seq().features[start * kD + 12 * kN + 1];  // head y
    for (int t = 0; t < T; ++t)
      for (int i = 0; i < kN; ++i)
        ASSERT_NEAR(x[t * kD + 12 * kN + 3 * i + 1],
                    ratio * fx.seq().features[(start + t) * kD + 12 * kN + 3 * i + 1], 1e-4);
    lo = std::min(lo, ratio);
    hi = std::max(hi, ratio);
  }
  EXPECT_GE(lo, StatureFactor(1.50) - 1e-6);
  EXPECT_LE(hi, StatureFactor(1.95) + 1e-6);
  EXPECT_LT(lo, 0.97);  // both ends are drawn
  EXPECT_GT(hi, 1.03);
}

// A body gliding 1 cm per frame along z: at speed v every tracker moves v cm per frame.
TEST(Augment, SamplerSpeedRangeChangesTheTrackerSpeed) {
  TempDir dir;
  Motion m = RandomSmplMotion(200, 60, 1);
  for (std::size_t f = 0; f < m.num_frames; ++f) {
    for (int j = 0; j < J; ++j) m.rotations[f * J + j] = Mat3::Identity();
    m.translations[f * J] = Vec3(0, 0.9, 0.01 * static_cast<double>(f));
  }
  WriteDataset(dir.path() + "/glide.apds", DatasetInfo{}, {MakeSequence(m, "glide", kN)});
  const auto data = Dataset::Load(dir.path() + "/glide.apds");
  const int T = 40;
  double lo = 1e9, hi = 0;
  for (std::uint64_t seed = 1; seed <= 16; ++seed) {
    SamplerOptions o;
    o.seed = seed;
    o.min_speed = 0.5;
    o.max_speed = 2.0;
    WindowSampler sampler(data, {0}, o);
    std::vector<float> x(T * kD), y(T * kTargetDim);
    sampler.Sample(0, 1, T, x.data(), y.data());
    const float* v0 = &x[15 * kN];
    const double speed = 100 * Vec3(v0[0], v0[1], v0[2]).norm();
    for (int t = 0; t < T; ++t)
      for (int i = 0; i < kN; ++i) {
        const float* v = &x[t * kD + 15 * kN + 3 * i];
        ASSERT_NEAR(100 * Vec3(v[0], v[1], v[2]).norm(), speed, 1e-3) << seed << " " << t;
      }
    lo = std::min(lo, speed);
    hi = std::max(hi, speed);
  }
  EXPECT_GE(lo, 0.5 - 1e-4);
  EXPECT_LE(hi, 2.0 + 1e-4);
  EXPECT_LT(lo, 0.9);
  EXPECT_GT(hi, 1.5);
}

// A sequence barely longer than the window plays at the fastest speed that fits, its times on
// its first and last frames to within rounding: every window is drawn (a 126-frame take and
// 120-frame windows once failed with "needs times -0.000000 to 125.000000").
TEST(Augment, ASequenceJustLongerThanTheWindowFitsAtAnySpeed) {
  TempDir dir;
  for (std::size_t frames : {41, 121, 126, 127}) {
    const std::string path = dir.path() + "/short" + std::to_string(frames) + ".apds";
    WriteDataset(path, DatasetInfo{}, {MakeSequence(RandomSmplMotion(frames, 60, 2), "s", kN)});
    const auto data = Dataset::Load(path);
    const int T = frames > 100 ? 120 : 40;
    SamplerOptions o;
    o.min_speed = 0.8;
    o.max_speed = 1.25;
    o.min_stature_m = 1.6;
    o.max_stature_m = 1.85;
    WindowSampler sampler(data, {0}, o);
    std::vector<float> x(64 * T * kD), y(64 * T * kTargetDim), c(64 * T * 2);
    EXPECT_NO_THROW(sampler.Sample(0, 64, T, x.data(), y.data(), c.data())) << frames;
    for (float v : x) ASSERT_TRUE(std::isfinite(v)) << frames;
  }
}

TEST(Augment, DeviceOffsetIsConstantAndBounded) {
  Fixture fx;
  const std::size_t T = 40;
  std::vector<TrackerPose> clean((T + 1) * kN), poses;
  PosesFromFeatures(fx.seq(), kN, 30, T, clean.data());
  DeviceNoise d;
  d.max_offset_m = 0.05;
  d.max_offset_deg = 10;
  double max_shift = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    std::mt19937_64 rng(seed);
    poses = clean;
    PerturbTrackers(d, T, kN, rng, poses.data());
    for (int i = 0; i < kN; ++i) {
      const Vec3 shift0 = clean[i].rotation.transpose() * (poses[i].position - clean[i].position);
      const Mat3 turn0 = clean[i].rotation.transpose() * poses[i].rotation;
      EXPECT_LE(shift0.norm(), 0.05 + 1e-9);
      EXPECT_LE(Eigen::AngleAxisd(turn0).angle(), Deg2Rad(10) + 1e-9);
      max_shift = std::max(max_shift, shift0.norm());
      for (std::size_t f = 1; f <= T; ++f) {
        const TrackerPose& c = clean[f * kN + i];
        const TrackerPose& p = poses[f * kN + i];
        ASSERT_LT((c.rotation.transpose() * (p.position - c.position) - shift0).norm(), 1e-9);
        ASSERT_LT((c.rotation.transpose() * p.rotation - turn0).norm(), 1e-9);
      }
    }
  }
  EXPECT_GT(max_shift, 0.02);
}

TEST(Augment, NoiseHasTheAskedSpread) {
  Fixture fx;
  const std::size_t T = 100;
  std::vector<TrackerPose> clean((T + 1) * kN);
  PosesFromFeatures(fx.seq(), kN, 10, T, clean.data());
  std::vector<TrackerPose> poses = clean;
  DeviceNoise d;
  d.noise_m = 0.01;
  d.noise_deg = 2;
  std::mt19937_64 rng(3);
  PerturbTrackers(d, T, kN, rng, poses.data());
  double sq = 0, sq_rot = 0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    sq += (poses[k].position - clean[k].position).squaredNorm();
    const double a = Eigen::AngleAxisd(clean[k].rotation.transpose() * poses[k].rotation).angle();
    sq_rot += a * a;
  }
  const double n = static_cast<double>(poses.size());
  EXPECT_NEAR(std::sqrt(sq / (3 * n)), 0.01, 0.001);
  EXPECT_NEAR(std::sqrt(sq_rot / (3 * n)), Deg2Rad(2), Deg2Rad(0.2));
}

TEST(Augment, DropoutHoldsTheLastPoseForAtMostTheGivenFrames) {
  Fixture fx;
  const std::size_t T = 40;
  std::vector<TrackerPose> clean((T + 1) * kN);
  PosesFromFeatures(fx.seq(), kN, 50, T, clean.data());
  DeviceNoise d;
  d.dropout = 1;
  d.max_dropout_frames = 8;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    std::mt19937_64 rng(seed);
    std::vector<TrackerPose> poses = clean;
    PerturbTrackers(d, T, kN, rng, poses.data());
    for (int i = 0; i < kN; ++i) {
      std::size_t held = 0, first = 0;
      for (std::size_t f = 0; f <= T; ++f) {
        const bool same = (poses[f * kN + i].position - clean[f * kN + i].position).norm() < 1e-12;
        if (same) continue;
        if (held == 0) first = f;
        ++held;
        ASSERT_EQ(poses[f * kN + i].position, clean[(first - 1) * kN + i].position);
        ASSERT_EQ(poses[f * kN + i].rotation, clean[(first - 1) * kN + i].rotation);
      }
      EXPECT_GE(held, 1u) << "every tracker drops out at probability 1";
      EXPECT_LE(held, 8u);
    }
  }
}

}  // namespace
}  // namespace ap
