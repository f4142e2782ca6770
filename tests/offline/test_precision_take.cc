// The shipped model at bf16 and int8 against float32 on a real take (CMU 01_01 from Debian's
// assimp-testmodels, retargeted, its trackers' features): the bodies the reduced precisions give
// stay within stated distances of float32's, frame by frame, through the whole stream.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/skeleton.h"
#include "offline/dataset.h"
#include "offline/take_trackers.h"
#include "runtime/features.h"
#include "runtime/network.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

// Pelvis-relative joint positions (metres) of the network's outputs for one frame.
std::vector<Vec3> Joints(const float* out) {
  std::array<Mat3, J> local, global;
  TargetsToLocalRotations(out, local.data());
  std::vector<Vec3> pos(J);
  const Vec3 zero = Vec3::Zero();
  ForwardKinematics(Smpl22(), local.data(), &zero, 1, global.data(), pos.data());
  return pos;
}

TEST(PrecisionOnARealTake, ShippedModelStaysNearFloat32) {
  const std::string model = std::string(AP_SOURCE_DIR) + "/models/avatarposer.safetensors";
  const std::string take = "/usr/share/assimp/models/BVH/01_01.bvh";
  if (!std::filesystem::exists(take)) GTEST_SKIP() << take << " missing (assimp-testmodels)";
  const SequenceArrays s = MakeSequence(TrackersFromBvh(take).body, "01_01", 3);
  const int F = FeatureDim(3);
  std::vector<std::vector<float>> outs[3];
  const kernels::Precision ps[3] = {kernels::Precision::kF32, kernels::Precision::kBF16,
                                    kernels::Precision::kInt8};
  for (int k = 0; k < 3; ++k) {
    LoadOptions o;
    o.precision = ps[k];
    const PoseNetwork net = PoseNetwork::Load(model, o);
    ASSERT_EQ(net.precision(), ps[k]);
    PoseNetwork::Stream stream = net.NewStream();
    for (std::size_t f = 0; f < s.frames; ++f) {
      outs[k].emplace_back(net.output_dim());
      stream.Push(s.features.data() + f * F, outs[k].back().data());
    }
  }
  // Stated tolerances (measured 2026-12-20 on this take, docs/runtime.md "Precisions"): the
  // mean joint distance from float32's body, the worst joint of any frame, and the mean
  // difference of the joints' frame-to-frame motion (the jitter a precision adds).
  const double mean_tol[3] = {0, 0.001, 0.002}, worst_tol[3] = {0, 0.01, 0.02},
               motion_tol[3] = {0, 0.0002, 0.0005};
  for (int k = 1; k < 3; ++k) {
    double sum = 0, worst = 0, motion = 0;
    std::vector<Vec3> a0, b0;
    for (std::size_t f = 0; f < s.frames; ++f) {
      const std::vector<Vec3> a = Joints(outs[0][f].data()), b = Joints(outs[k][f].data());
      for (int j = 0; j < J; ++j) {
        const double d = (a[j] - b[j]).norm();
        sum += d;
        worst = std::max(worst, d);
        if (f > 0) motion += ((b[j] - b0[j]) - (a[j] - a0[j])).norm();
      }
      a0 = a;
      b0 = b;
    }
    const double n = J * static_cast<double>(s.frames);
    const double mean = sum / n, dmotion = motion / (n - J);
    std::printf(
        "%s vs f32 on 01_01 (%zu frames): mean joint distance %.3f cm, worst %.2f cm, "
        "motion difference %.4f cm/frame\n",
        kernels::PrecisionName(ps[k]), s.frames, 100 * mean, 100 * worst, 100 * dmotion);
    EXPECT_LT(mean, mean_tol[k]) << kernels::PrecisionName(ps[k]);
    EXPECT_LT(worst, worst_tol[k]) << kernels::PrecisionName(ps[k]);
    EXPECT_LT(dmotion, motion_tol[k]) << kernels::PrecisionName(ps[k]);
    EXPECT_GT(mean, 0) << kernels::PrecisionName(ps[k]) << " ran as float32";
  }
}

}  // namespace
}  // namespace ap
