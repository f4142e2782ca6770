// Tracker features: the documented layout, and augmentation (world yaw / shift, leaf twist)
// equal to recomputing features on a transformed motion.
#include <gtest/gtest.h>

#include <random>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/features.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

struct Sequence {
  std::vector<Mat3> local, global;
  std::vector<Vec3> trans, pos;
};

Sequence RandomSequence(std::size_t F, std::mt19937& rng) {
  std::normal_distribution<double> n(0, 0.3);
  Sequence s;
  s.local.resize(F * J);
  s.trans.resize(F);
  for (std::size_t f = 0; f < F; ++f) {
    for (int j = 0; j < J; ++j)
      s.local[f * J + j] = AxisAngleToMatrix(Vec3(n(rng), n(rng), n(rng)));
    s.trans[f] = Vec3(n(rng), 1 + n(rng), n(rng));
  }
  s.global.resize(F * J);
  s.pos.resize(F * J);
  ForwardKinematics(Smpl22(), s.local.data(), s.trans.data(), F, s.global.data(), s.pos.data());
  return s;
}

TEST(Features, LayoutMatchesTheOfficialOrder) {
  std::mt19937 rng(1);
  const Sequence s = RandomSequence(3, rng);
  std::vector<float> x(3 * 54);
  SequenceFeatures(s.global.data(), s.pos.data(), 3, J, 3, x.data());
  const int joints[3] = {15, 20, 21};
  for (int f = 0; f < 3; ++f) {
    const float* xf = x.data() + f * 54;
    const int prev = f == 0 ? 0 : f - 1;
    for (int i = 0; i < 3; ++i) {
      const Mat3& R = s.global[f * J + joints[i]];
      const Mat3 V = s.global[prev * J + joints[i]].transpose() * R;
      for (int r = 0; r < 3; ++r) {
        EXPECT_FLOAT_EQ(xf[6 * i + r], static_cast<float>(R(r, 0)));      // column 0 first
        EXPECT_FLOAT_EQ(xf[6 * i + 3 + r], static_cast<float>(R(r, 1)));  // then column 1
        EXPECT_FLOAT_EQ(xf[18 + 6 * i + r], static_cast<float>(V(r, 0)));
        EXPECT_FLOAT_EQ(xf[36 + 3 * i + r], static_cast<float>(s.pos[f * J + joints[i]][r]));
        const double v = s.pos[f * J + joints[i]][r] - s.pos[prev * J + joints[i]][r];
        EXPECT_NEAR(xf[45 + 3 * i + r], v, 1e-6);
      }
    }
  }
  // First frame: zero velocities, identity rotation velocity.
  EXPECT_FLOAT_EQ(x[18], 1.0f);
  EXPECT_FLOAT_EQ(x[45], 0.0f);
}

TEST(Features, TransformEqualsFeaturesOfTransformedMotion) {
  std::mt19937 rng(2);
  const std::size_t F = 6;
  Sequence s = RandomSequence(F, rng);
  const Mat3 yaw = Eigen::AngleAxisd(1.1, Vec3::UnitY()).toRotationMatrix();
  const Vec3 shift(0.7, 0, -1.3);
  for (int n : {3, 4}) {
    const int D = FeatureDim(n);
    std::vector<float> a(F * D), b(F * D), ta(F * 132), tb(F * 132);
    SequenceFeatures(s.global.data(), s.pos.data(), F, J, n, a.data());
    TransformFeatures(a.data(), F, n, yaw, shift);
    for (std::size_t f = 0; f < F; ++f) PoseTargets(&s.local[f * J], ta.data() + f * 132);
    TransformTargets(ta.data(), F, yaw);
    // The same motion, turned and moved in the world.
    Sequence t = s;
    for (std::size_t f = 0; f < F; ++f) {
      t.local[f * J] = yaw * s.local[f * J];
      t.trans[f] = yaw * (s.trans[f] + Smpl22().offsets[0]) + shift - Smpl22().offsets[0];
    }
    ForwardKinematics(Smpl22(), t.local.data(), t.trans.data(), F, t.global.data(), t.pos.data());
    SequenceFeatures(t.global.data(), t.pos.data(), F, J, n, b.data());
    for (std::size_t i = 0; i < F * D; ++i) EXPECT_NEAR(a[i], b[i], 1e-5) << i;
    for (std::size_t f = 0; f < F; ++f) PoseTargets(&t.local[f * J], tb.data() + f * 132);
    for (std::size_t i = 0; i < F * 132; ++i) EXPECT_NEAR(ta[i], tb[i], 1e-6) << i;
  }
}

TEST(Features, LeafTwistEqualsFeaturesOfTwistedMotion) {
  std::mt19937 rng(4);
  const std::size_t F = 6;
  const Sequence s = RandomSequence(F, rng);
  const double angles[] = {0.9, -1.4, 0.6};  // head, left wrist, right wrist
  const double rates[] = {0.2, -0.35, 0.1};  // radians per frame
  const int D = FeatureDim(3);
  for (const double* rate : {static_cast<const double*>(nullptr), rates}) {
    SCOPED_TRACE(rate ? "turning twist" : "constant twist");
    std::vector<float> a(F * D), b(F * D), ta(F * 132), tb(F * 132);
    SequenceFeatures(s.global.data(), s.pos.data(), F, J, 3, a.data());
    for (std::size_t f = 0; f < F; ++f) PoseTargets(&s.local[f * J], ta.data() + f * 132);
    TwistLeafTrackers(a.data(), ta.data(), F, 3, angles, rate);
    // The same motion with the head and wrists turned about the bones into them.
    Sequence t = s;
    const int leaves[] = {smpl::kHead, smpl::kLeftWrist, smpl::kRightWrist};
    auto twist = [&](int i, double f) {
      const double a_f =
          angles[i] + (rate ? rate[i] : 0.0) * (f - 0.5 * static_cast<double>(F - 1));
      return Mat3(Eigen::AngleAxisd(a_f, Smpl22().offsets[leaves[i]].normalized()));
    };
    for (int i = 0; i < 3; ++i)
      for (std::size_t f = 0; f < F; ++f)
        t.local[f * J + leaves[i]] = s.local[f * J + leaves[i]] * twist(i, static_cast<double>(f));
    ForwardKinematics(Smpl22(), t.local.data(), t.trans.data(), F, t.global.data(), t.pos.data());
    for (std::size_t k = 0; k < F * J; ++k) EXPECT_LT((t.pos[k] - s.pos[k]).norm(), 1e-12);
    SequenceFeatures(t.global.data(), t.pos.data(), F, J, 3, b.data());
    for (std::size_t f = 0; f < F; ++f) PoseTargets(&t.local[f * J], tb.data() + f * 132);
    // Frame 0's rotation velocity is against the (twisted) frame before the window, which the
    // features of this sequence do not hold: R_{-1}^T V_0 R_0 with V_0 of the untwisted take.
    std::vector<float> c(F * D);
    SequenceFeatures(s.global.data(), s.pos.data(), F, J, 3, c.data());
    for (int i = 0; i < 3; ++i) {
      const Mat3 v0 = SixDToMatrix(
          Vec6(Eigen::Map<const Eigen::Matrix<float, 6, 1>>(c.data() + 18 + 6 * i).cast<double>()));
      const Vec6 d = MatrixToSixD(Mat3(twist(i, -1).transpose() * v0 * twist(i, 0)));
      float expect[6];
      for (int k = 0; k < 6; ++k) expect[k] = static_cast<float>(d[k]);
      for (int k = 0; k < 6; ++k) {
        EXPECT_NEAR(a[18 + 6 * i + k], expect[k], 1e-5) << i;
        b[18 + 6 * i + k] = expect[k];
      }
    }
    for (std::size_t i = 0; i < F * D; ++i) EXPECT_NEAR(a[i], b[i], 1e-5) << i;
    for (std::size_t i = 0; i < F * 132; ++i) EXPECT_NEAR(ta[i], tb[i], 1e-5) << i;
    // Something did change: the head's orientation feature.
    EXPECT_GT(std::abs(a[0] - c[0]) + std::abs(a[2] - c[2]), 1e-2);
  }
}

TEST(Features, LeafTwistRefusesThePelvisTracker) {
  std::vector<float> x(FeatureDim(4), 0.f), y(132, 0.f);
  const double angles[] = {0, 0, 0, 0.3};
  try {
    TwistLeafTrackers(x.data(), y.data(), 1, 4, angles);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("SMPL joint 0 is not a leaf"), std::string::npos)
        << e.what();
  }
}

// Mirroring features and targets equals the features and targets of the mirror-image motion:
// globals M G_twin M, positions M p_twin, locals M L_twin M (M = diag(-1, 1, 1)); twice is the
// identity; FK of the mirrored targets is the mirrored body to within SMPL's 2 mm asymmetry.
TEST(Features, MirrorEqualsFeaturesOfMirroredMotion) {
  std::mt19937 rng(6);
  const std::size_t F = 5;
  const Sequence s = RandomSequence(F, rng);
  const Mat3 M = Vec3(-1, 1, 1).asDiagonal();
  Sequence t = s;
  for (std::size_t f = 0; f < F; ++f)
    for (int k = 0; k < J; ++k) {
      const std::size_t i = f * J + static_cast<std::size_t>(k);
      const std::size_t twin = f * J + static_cast<std::size_t>(MirrorJoint(k));
      t.global[i] = M * s.global[twin] * M;
      t.pos[i] = M * s.pos[twin];
      t.local[i] = M * s.local[twin] * M;
    }
  for (int n : {3, 4}) {
    const int D = FeatureDim(n);
    std::vector<float> a(F * D), b(F * D), ta(F * 132), tb(F * 132);
    SequenceFeatures(s.global.data(), s.pos.data(), F, J, n, a.data());
    const std::vector<float> original = a;
    MirrorFeatures(a.data(), F, n);
    SequenceFeatures(t.global.data(), t.pos.data(), F, J, n, b.data());
    for (std::size_t i = 0; i < F * D; ++i) EXPECT_NEAR(a[i], b[i], 1e-6) << i;
    MirrorFeatures(a.data(), F, n);
    EXPECT_EQ(a, original);
    for (std::size_t f = 0; f < F; ++f) {
      PoseTargets(&s.local[f * J], ta.data() + f * 132);
      PoseTargets(&t.local[f * J], tb.data() + f * 132);
    }
    MirrorTargets(ta.data(), F);
    for (std::size_t i = 0; i < F * 132; ++i) EXPECT_NEAR(ta[i], tb[i], 1e-6) << i;
  }
  // FK of the mirrored rotations, root mirrored: the mirrored body, to SMPL's asymmetry.
  std::vector<Vec3> trans(F), pos(F * J);
  std::vector<Mat3> glob(F * J);
  const Vec3 root = Smpl22().offsets[0];
  for (std::size_t f = 0; f < F; ++f) trans[f] = M * (s.trans[f] + root) - root;
  ForwardKinematics(Smpl22(), t.local.data(), trans.data(), F, glob.data(), pos.data());
  double worst = 0;
  for (std::size_t i = 0; i < F * J; ++i) worst = std::max(worst, (pos[i] - t.pos[i]).norm());
  EXPECT_LT(worst, 0.02);
  EXPECT_GT(worst, 1e-5);  // SMPL is not exactly symmetric: the comparison can tell
  for (int k = 0; k < J; ++k) EXPECT_EQ(MirrorJoint(MirrorJoint(k)), k);
}

TEST(Features, TargetsRoundTrip) {
  std::mt19937 rng(3);
  const Sequence s = RandomSequence(1, rng);
  std::vector<float> t(132);
  PoseTargets(s.local.data(), t.data());
  std::vector<Mat3> back(J);
  TargetsToLocalRotations(t.data(), back.data());
  for (int j = 0; j < J; ++j) EXPECT_LT((back[j] - s.local[j]).norm(), 1e-6);
}

// The first three trackers' features sit at FeatureColumnWithMoreTrackers in the four-tracker
// layout, and the columns no three-tracker column maps to are exactly the pelvis tracker's.
TEST(Features, ColumnsOfThreeTrackersInTheFourTrackerLayout) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<TrackerPose> cur(4), prev(4);
  for (int i = 0; i < 4; ++i) {
    cur[i] = {AxisAngleToMatrix(Vec3(u(rng), u(rng), u(rng))), Vec3(u(rng), u(rng), u(rng))};
    prev[i] = {AxisAngleToMatrix(Vec3(u(rng), u(rng), u(rng))), Vec3(u(rng), u(rng), u(rng))};
  }
  std::vector<float> three(FeatureDim(3)), four(FeatureDim(4)), moved(FeatureDim(4));
  TrackerFeatures(cur.data(), prev.data(), 3, three.data());
  TrackerFeatures(cur.data(), prev.data(), 4, four.data());
  std::vector<bool> hit(FeatureDim(4), false);
  for (int k = 0; k < FeatureDim(3); ++k) {
    const int c = FeatureColumnWithMoreTrackers(k, 3, 4);
    ASSERT_FALSE(hit[c]) << "two columns land on " << c;
    hit[c] = true;
    EXPECT_EQ(four[c], three[k]) << k;
  }
  // The rest are the pelvis tracker's: changing it changes only those.
  cur[3].position += Vec3(0.5, 0.5, 0.5);
  cur[3].rotation = cur[3].rotation * AxisAngleToMatrix(Vec3(0.2, 0.3, 0.1));
  TrackerFeatures(cur.data(), prev.data(), 4, moved.data());
  for (int c = 0; c < FeatureDim(4); ++c)
    if (hit[c]) {
      EXPECT_EQ(moved[c], four[c]) << c;
    }
  int changed = 0;
  for (int c = 0; c < FeatureDim(4); ++c) changed += !hit[c] && moved[c] != four[c];
  EXPECT_EQ(changed, 18);  // all of the pelvis tracker's columns
  EXPECT_THROW(FeatureColumnWithMoreTrackers(54, 3, 4), Error);
  EXPECT_THROW(FeatureColumnWithMoreTrackers(0, 4, 3), Error);
}

}  // namespace
}  // namespace ap
