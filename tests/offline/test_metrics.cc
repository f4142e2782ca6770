// Each metric on hand-made sequences with answers computed by hand.
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/skeleton.h"
#include "offline/metrics.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

std::vector<Vec3> Still(std::size_t F) { return std::vector<Vec3>(F * J, Vec3::Zero()); }

TEST(Metrics, ConstantOffsetGivesItsLengthForPositionErrors) {
  const std::size_t F = 10;
  auto gt = Still(F), pred = Still(F), aa = Still(F);
  for (auto& p : pred) p = Vec3(0.03, 0.04, 0);  // 5 cm everywhere
  const SequenceMetrics m = ComputeMetrics("s", pred, gt, aa, aa, 60);
  EXPECT_NEAR(m.mpjpe_cm, 5.0, 1e-9);
  EXPECT_NEAR(m.hpe_cm, 5.0, 1e-9);
  EXPECT_NEAR(m.upe_cm, 5.0, 1e-9);
  EXPECT_NEAR(m.lpe_cm, 5.0, 1e-9);
  EXPECT_NEAR(m.rootpe_cm, 5.0, 1e-9);
  EXPECT_NEAR(m.mpjve_cms, 0.0, 1e-9);  // same velocities
  EXPECT_NEAR(m.jitter, 0.0, 1e-9);
  EXPECT_NEAR(m.mpjre_deg, 0.0, 1e-12);
}

TEST(Metrics, JointGroupsUseTheirJoints) {
  const std::size_t F = 2;
  auto gt = Still(F), pred = Still(F), aa = Still(F);
  for (std::size_t f = 0; f < F; ++f) pred[f * J + 20] = Vec3(0.22, 0, 0);  // left wrist 22 cm
  const SequenceMetrics m = ComputeMetrics("s", pred, gt, aa, aa, 60);
  EXPECT_NEAR(m.hpe_cm, 11.0, 1e-9);       // (22 + 0) / 2
  EXPECT_NEAR(m.upe_cm, 22.0 / 13, 1e-9);  // one of 13 upper joints
  EXPECT_NEAR(m.lpe_cm, 0.0, 1e-12);
  EXPECT_NEAR(m.mpjpe_cm, 22.0 / J, 1e-9);  // one of 22 joints
  EXPECT_NEAR(m.rootpe_cm, 0.0, 1e-12);
}

TEST(Metrics, RotationErrorIsPerComponentWrappedAndGeodesic) {
  const std::size_t F = 1;
  auto p = Still(F), gt_aa = Still(F), pred_aa = Still(F);
  pred_aa[3] = Vec3(0.1, 0, 0);  // joint 3: 0.1 rad about x
  pred_aa[0] = Vec3(1, 1, 1);    // the root is excluded
  gt_aa[5] = Vec3(0, 3.1, 0);    // joint 5: 3.1 vs -3.1: wraps to 0.0832
  pred_aa[5] = Vec3(0, -3.1, 0);
  const SequenceMetrics m = ComputeMetrics("s", p, p, pred_aa, gt_aa, 60);
  const double wrapped = 2 * kPi - 6.2;
  EXPECT_NEAR(m.mpjre_deg, Rad2Deg((0.1 + wrapped) / 63), 1e-9);
  EXPECT_NEAR(m.mpjre_geodesic_deg, Rad2Deg((0.1 + wrapped) / 21), 1e-6);
}

// Floor penetration: how far the lower ball-of-foot joint is below its contact height, per
// frame, averaged; a body standing on the floor scores 0.
TEST(Metrics, FloorPenetration) {
  const std::size_t F = 4;
  std::vector<Vec3> gt(F * J, Vec3(0, 1, 0)), pred = gt, aa(F * J, Vec3::Zero());
  for (std::size_t f = 0; f < F; ++f) {
    gt[f * J + 10].y() = gt[f * J + 11].y() = kSmplFootContact;               // on the floor
    pred[f * J + 10].y() = kSmplFootContact - 0.02 * static_cast<double>(f);  // sinking
    pred[f * J + 11].y() = 0.3;                                               // lifted
  }
  const SequenceMetrics m = ComputeMetrics("s", pred, gt, aa, aa, 60);
  EXPECT_NEAR(m.floor_penetration_cm, (0 + 2 + 4 + 6) / 4.0, 1e-9);
  EXPECT_NEAR(m.floor_penetration_gt_cm, 0.0, 1e-12);
}

TEST(Metrics, VelocityJitterAndFootSkating) {
  const std::size_t F = 5;
  auto gt = Still(F), pred = Still(F), aa = Still(F);
  // Prediction: every joint moves 1 cm per frame along x (GT still): 0.6 m/s at 60 Hz.
  for (std::size_t f = 0; f < F; ++f)
    for (int j = 0; j < J; ++j) pred[f * J + j] = Vec3(0.01 * static_cast<double>(f), 0, 0);
  SequenceMetrics m = ComputeMetrics("s", pred, gt, aa, aa, 60);
  EXPECT_NEAR(m.mpjve_cms, 60.0, 1e-9);
  for (double e : m.joint_ve_cms) EXPECT_NEAR(e, 60.0, 1e-9);
  // One joint faster: its own velocity error, and MPJVE is the mean over joints.
  auto faster = pred;
  for (std::size_t f = 0; f < F; ++f) faster[f * J + 7].x() *= 3;
  const SequenceMetrics k = ComputeMetrics("s", faster, gt, aa, aa, 60);
  EXPECT_NEAR(k.joint_ve_cms[7], 180.0, 1e-9);
  EXPECT_NEAR(k.joint_ve_cms[6], 60.0, 1e-9);
  EXPECT_NEAR(k.mpjve_cms, (21 * 60.0 + 180.0) / J, 1e-9);
  EXPECT_NEAR(AverageMetrics({m, k}).joint_ve_cms[7], 120.0, 1e-9);
  EXPECT_NEAR(m.foot_skate_cms, 60.0, 1e-9);  // GT feet still: every frame counts
  EXPECT_NEAR(m.jitter, 0.0, 1e-9);           // constant velocity: no jerk
  // A single 1 cm step at frame 2 of joint 0: third differences of 1, -2, 1 (x 0.01 m).
  pred = Still(F);
  pred[2 * J] = Vec3(0.01, 0, 0);
  m = ComputeMetrics("s", pred, gt, aa, aa, 10);
  // |d3| at t=0: p3-3p2+3p1-p0 = -0.03; t=1: p4-3p3+3p2-p1 = 0.03 -> mean over 2*22 terms.
  EXPECT_NEAR(m.jitter, (0.03 + 0.03) / (2 * J) * 1000 / 100, 1e-9);
  EXPECT_NEAR(m.jitter_gt, 0.0, 1e-12);
  // Feet moving vertically only do not skate; GT feet moving fast are not counted.
  pred = Still(F);
  for (std::size_t f = 0; f < F; ++f) pred[f * J + 10] = Vec3(0, 0.05 * static_cast<double>(f), 0);
  EXPECT_NEAR(ComputeMetrics("s", pred, gt, aa, aa, 60).foot_skate_cms, 0.0, 1e-12);
}

TEST(Metrics, AverageIsOverSequencesAndShapesAreChecked) {
  SequenceMetrics a, b;
  a.frames = 10;
  a.mpjpe_cm = 2;
  b.frames = 30;
  b.mpjpe_cm = 4;
  const SequenceMetrics m = AverageMetrics({a, b});
  EXPECT_DOUBLE_EQ(m.mpjpe_cm, 3.0);  // not frame-weighted
  EXPECT_EQ(m.frames, 40u);
  auto p = Still(2);
  auto q = Still(3);
  EXPECT_THROW(ComputeMetrics("s", p, q, p, p, 60), Error);
}

TEST(Metrics, PerJointErrorsAreMeansOverFramesAndGroupsAreTheirMeans) {
  const std::size_t F = 2;
  auto gt = Still(F), pred = Still(F), aa = Still(F);
  pred[0 * J + 20] = Vec3(0.22, 0, 0);  // left wrist: 22 cm in frame 0, 11 cm in frame 1
  pred[1 * J + 20] = Vec3(0, 0.11, 0);
  pred[1 * J + 4] = Vec3(0, 0, 0.04);  // left knee: 4 cm in frame 1
  const SequenceMetrics m = ComputeMetrics("s", pred, gt, aa, aa, 60);
  for (int j = 0; j < J; ++j) {
    const double want = j == 20 ? 16.5 : j == 4 ? 2.0 : 0.0;
    EXPECT_NEAR(m.joint_pe_cm[j], want, 1e-9) << "joint " << j;
  }
  EXPECT_NEAR(m.mpjpe_cm, (16.5 + 2.0) / J, 1e-9);
  EXPECT_NEAR(m.hpe_cm, 16.5 / 2, 1e-9);
  EXPECT_NEAR(m.lpe_cm, 2.0 / 9, 1e-9);
  // Averaged over sequences like the others.
  SequenceMetrics other;
  other.joint_pe_cm[20] = 3.5;
  EXPECT_NEAR(AverageMetrics({m, other}).joint_pe_cm[20], 10.0, 1e-9);
  EXPECT_NEAR(AverageMetrics({m, other}).joint_pe_cm[4], 1.0, 1e-9);
}

TEST(Metrics, ErrorTraceHasEachFramesMpjpeAndHandError) {
  const std::size_t F = 3;
  auto gt = Still(F), pred = Still(F);
  pred[0 * J + 21] = Vec3(0.10, 0, 0);                             // frame 0: right wrist
  for (int j = 0; j < J; ++j) pred[1 * J + j] = Vec3(0, 0.02, 0);  // frame 1: all 2 cm
  const ErrorTrace t = ComputeErrorTrace("take", pred, gt, 30);
  EXPECT_EQ(t.name, "take");
  EXPECT_EQ(t.fps, 30);
  ASSERT_EQ(t.mpjpe_cm.size(), F);
  ASSERT_EQ(t.hpe_cm.size(), F);
  EXPECT_NEAR(t.mpjpe_cm[0], 10.0 / J, 1e-9);
  EXPECT_NEAR(t.hpe_cm[0], 5.0, 1e-9);
  EXPECT_NEAR(t.mpjpe_cm[1], 2.0, 1e-9);
  EXPECT_NEAR(t.hpe_cm[1], 2.0, 1e-9);
  EXPECT_NEAR(t.mpjpe_cm[2], 0.0, 1e-12);
  // The trace's mean is the sequence's MPJPE.
  const SequenceMetrics m = ComputeMetrics("take", pred, gt, Still(F), Still(F), 30);
  EXPECT_NEAR((t.mpjpe_cm[0] + t.mpjpe_cm[1] + t.mpjpe_cm[2]) / 3, m.mpjpe_cm, 1e-12);
  EXPECT_THROW(ComputeErrorTrace("take", Still(2), gt, 30), Error);
  EXPECT_THROW(ComputeErrorTrace("take", pred, gt, 0), Error);
}

}  // namespace
}  // namespace ap
