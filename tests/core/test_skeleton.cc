// Skeleton and FK: SMPL-22 rest pose reproduces the table; FK and global-to-local are inverse.
#include <gtest/gtest.h>

#include <random>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/motion.h"
#include "core/skeleton.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

TEST(Skeleton, Smpl22MatchesReferenceTable) {
  const Skeleton& s = Smpl22();
  ASSERT_EQ(s.size(), J);
  EXPECT_EQ(s.Validate(), "");
  const std::vector<int> parents = {-1, 0, 0, 0, 1,  2,  3,  4,  5,  6,  7,
                                    8,  9, 9, 9, 12, 13, 14, 16, 17, 18, 19};
  EXPECT_EQ(s.parents, parents);
  EXPECT_EQ(s.names[smpl::kHead], "head");
  EXPECT_EQ(s.Find("left_wrist"), 20);
  EXPECT_EQ(s.Find("right_wrist"), 21);
  EXPECT_EQ(s.Find("tail"), -1);
  // smpl22.md: left_hip - pelvis = (0.069520, -0.091406, -0.006815).
  EXPECT_NEAR((s.offsets[1] - Vec3(0.069520, -0.091406, -0.006815)).norm(), 0,
              2e-6);  // table rounding
}

TEST(Skeleton, FkOfRestPoseReproducesRestJoints) {
  const Skeleton& s = Smpl22();
  std::vector<Mat3> local(J, Mat3::Identity());
  Vec3 trans = Vec3::Zero();
  std::vector<Vec3> pos(J);
  ForwardKinematics(s, local.data(), &trans, 1, nullptr, pos.data());
  // A few rows of the table, exactly.
  EXPECT_NEAR((pos[0] - Vec3(-0.001795, -0.223333, 0.028219)).norm(), 0, 1e-12);
  EXPECT_NEAR((pos[15] - Vec3(0.004990, 0.352572, 0.036532)).norm(), 0, 1e-12);
  EXPECT_NEAR((pos[20] - Vec3(0.681284, 0.222165, -0.043545)).norm(), 0, 1e-12);
  EXPECT_NEAR((pos[11] - Vec3(-0.117354, -1.142983, 0.096085)).norm(), 0, 1e-12);
  const auto rest = s.RestPositions();
  for (int j = 0; j < J; ++j) EXPECT_NEAR((pos[j] - rest[j]).norm(), 0, 1e-12);
  // Left is +X: left joints have positive x.
  for (int j : {1, 4, 7, 10, 13, 16, 18, 20}) EXPECT_GT(pos[j].x(), 0) << s.names[j];
}

TEST(Skeleton, FkThenGlobalToLocalIsIdentityAndBonesKeepLength) {
  const Skeleton& s = Smpl22();
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  const std::size_t F = 20;
  std::vector<Mat3> local(F * J), global(F * J), back(F * J);
  std::vector<Vec3> trans(F), pos(F * J);
  for (auto& R : local) R = Quat(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
  for (auto& t : trans) t = Vec3(n(rng), n(rng), n(rng));
  ForwardKinematics(s, local.data(), trans.data(), F, global.data(), pos.data());
  GlobalToLocal(s, global.data(), F, back.data());
  for (std::size_t i = 0; i < F * J; ++i) EXPECT_LT((back[i] - local[i]).norm(), 1e-12);
  for (std::size_t f = 0; f < F; ++f) {
    EXPECT_LT((pos[f * J] - (trans[f] + s.offsets[0])).norm(), 1e-12);
    for (std::size_t j = 1; j < J; ++j) {
      const double len = (pos[f * J + j] - pos[f * J + s.parents[j]]).norm();
      EXPECT_NEAR(len, s.offsets[j].norm(), 1e-12);
    }
  }
}

TEST(Skeleton, RotatingTheRootRotatesTheBody) {
  const Skeleton& s = Smpl22();
  std::vector<Mat3> local(J, Mat3::Identity());
  local[0] = Eigen::AngleAxisd(kPi, Vec3::UnitY()).toRotationMatrix();  // turn around
  Vec3 trans = Vec3::Zero();
  std::vector<Vec3> pos(J);
  ForwardKinematics(s, local.data(), &trans, 1, nullptr, pos.data());
  EXPECT_LT(pos[20].x(), 0);  // the left wrist is now on -X
}

TEST(Skeleton, ValidateReportsWhatIsWrong) {
  Skeleton s = Smpl22();
  s.parents[5] = 7;
  EXPECT_NE(s.Validate().find("joint 5 ('right_knee') has parent 7"), std::string::npos);
  s = Smpl22();
  s.offsets.pop_back();
  EXPECT_NE(s.Validate().find("must agree"), std::string::npos);
}

TEST(Motion, GlobalPoseUsesPerFrameTranslations) {
  Motion m = test::RestMotion(2);
  m.translations[J + 0] += Vec3(1, 0, 0);  // frame 1: root moves 1 m along x
  std::vector<Vec3> pos;
  m.GlobalPose(nullptr, &pos);
  for (int j = 0; j < J; ++j) EXPECT_NEAR((pos[J + j] - pos[j] - Vec3(1, 0, 0)).norm(), 0, 1e-12);
}

}  // namespace
}  // namespace ap

namespace ap {
namespace {

TEST(Motion, ResampleInterpolatesRotationsAndTranslations) {
  Motion m = test::RestMotion(3, 30);
  for (int f = 0; f < 3; ++f) {
    m.rotations[f * J + 18] = Eigen::AngleAxisd(0.3 * f, Vec3::UnitY()).toRotationMatrix();
    m.translations[f * J] = Vec3(0.1 * f, 1, 0);
  }
  const Motion r = Resample(m, 60);
  ASSERT_EQ(r.num_frames, 5u);  // 0, 1/60, ..., 4/60 s
  EXPECT_DOUBLE_EQ(r.fps, 60);
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR((r.translations[k * J] - Vec3(0.05 * k, 1, 0)).norm(), 0, 1e-12);
    const Mat3 want = Eigen::AngleAxisd(0.15 * k, Vec3::UnitY()).toRotationMatrix();
    EXPECT_LT((r.rotations[k * J + 18] - want).norm(), 1e-12) << k;
  }
  EXPECT_THROW(Resample(m, 0), Error);
}

}  // namespace
}  // namespace ap
