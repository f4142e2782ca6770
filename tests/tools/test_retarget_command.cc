// `avatarposer retarget` on SMPL takes as `convert` writes them (issue 32): an SMPL rig keeps its
// rotations and says so, --estimate-frames estimates them and prints what the take's geometry
// left to its mean pose, and a bad value of the flag is a usage error.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "../motion_fixtures.h"
#include "../run_command.h"
#include "io/bvh.h"
#include "io/export.h"

namespace ap {
namespace {

// `avatarposer retarget args`, stdout in output.
test::CommandResult Retarget(const std::string& args) {
  return test::RunCommand("'" + std::string(AP_BIN_DIR) + "/avatarposer' retarget " + args);
}

// The largest angle between the local rotations of an SMPL-22 motion read from a BVH (joints in
// the file's depth-first order) and those of `truth` (SMPL-22 order).
double MaxRotationDeg(const Motion& read, const Motion& truth) {
  EXPECT_EQ(read.num_frames, truth.num_frames);
  double max = 0;
  for (std::size_t f = 0; f < std::min(read.num_frames, truth.num_frames); ++f)
    for (int k = 0; k < smpl::kNumJoints; ++k) {
      const int j = read.skeleton.Find(Smpl22().names[k]);
      const Mat3 d = read.rotations[f * smpl::kNumJoints + j].transpose() *
                     truth.rotations[f * smpl::kNumJoints + k];
      max = std::max(max, Rad2Deg(MatrixToAxisAngle(d).norm()));
    }
  return max;
}

// Written as BVH text twice (the take, the result), each rotation is within 2 x 1.5e-3 deg of
// the truth (6 significant digits per Euler angle).
constexpr double kTwiceThroughBvhDeg = 3e-3;

TEST(RetargetCommand, AnSmplTakeKeepsItsRotationsUnlessAskedToEstimate) {
  test::TempDir dir;
  const std::string in = dir / "take.bvh", out = dir / "out.bvh";
  const Motion truth = test::ShapedSmplTake(120, 60, 21);
  WriteBvh(in, truth);
  test::CommandResult r = Retarget("'" + in + "' '" + out + "' --map smpl");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("joint frames: kept, the rig is SMPL-22 in SMPL's rest pose"),
            std::string::npos)
      << r.output;
  EXPECT_LT(MaxRotationDeg(ReadBvhMotion(out), truth), kTwiceThroughBvhDeg);

  r = Retarget("'" + in + "' '" + out + "' --map smpl --estimate-frames");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("joint frames: estimated from the take's geometry (--estimate-frames)"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("spine1: twist about its bone"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("hardly bends"), std::string::npos) << r.output;
}

// The path: an AMASS sequence, `convert` to BVH, `retarget --map smpl`.
TEST(RetargetCommand, AnAmassSequenceThroughConvertKeepsItsRotations) {
  test::TempDir dir;
  const std::string npz = dir / "take.npz", bvh = dir / "take.bvh", out = dir / "out.bvh";
  const Motion truth = test::ShapedSmplTake(120, 60, 24);
  WriteAmassNpz(npz, truth);
  const test::CommandResult c = test::RunCommand(
      "'" + std::string(AP_BIN_DIR) + "/avatarposer' convert '" + npz + "' '" + bvh + "'");
  ASSERT_EQ(c.exit_code, 0) << c.error;
  const test::CommandResult r = Retarget("'" + bvh + "' '" + out + "' --map smpl");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("joint frames: kept"), std::string::npos) << r.output;
  EXPECT_LT(MaxRotationDeg(ReadBvhMotion(out), truth), kTwiceThroughBvhDeg);
}

TEST(RetargetCommand, StraightArmsAreNamedInTheReport) {
  test::TempDir dir;
  const std::string in = dir / "straight.bvh", out = dir / "out.bvh";
  WriteBvh(in, test::ShapedSmplTake(120, 60, 22, 0, true));
  const test::CommandResult r = Retarget("'" + in + "' '" + out + "' --map smpl --estimate-frames");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("undetermined by the take's geometry"), std::string::npos) << r.output;
  for (const char* line : {"left_shoulder: twist about its bone, for the left_elbow hardly bends",
                           "right_elbow: twist about its bone, for the right_elbow hardly bends"})
    EXPECT_NE(r.output.find(line), std::string::npos) << line << "\n" << r.output;
}

TEST(RetargetCommand, ABadFlagValueIsAUsageError) {
  test::TempDir dir;
  const std::string in = dir / "take.bvh";
  WriteBvh(in, test::ShapedSmplTake(10, 60, 23));
  const test::CommandResult r =
      Retarget("'" + in + "' '" + (dir / "out.bvh") + "' --estimate-frames=maybe");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--estimate-frames"), std::string::npos) << r.error;
}

}  // namespace
}  // namespace ap
