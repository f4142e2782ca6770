// AMASS .npz export: MotionToAmass / WriteAmassNpz against LoadAmass (the round trip gives the
// same FK joint positions to 1e-6), known values of the Y-up to Z-up conversion (an upright
// root is +90 degrees about X in AMASS, up is +Z, trans = pelvis - J0), member shapes and types,
// 156-column poses, non-SMPL motions rejected, ReadMotionFile by extension, atomic writes.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "io/amass.h"
#include "io/bvh.h"
#include "io/export.h"
#include "io/npy.h"

namespace ap {
namespace {

using test::RandomSmplMotion;
using test::TempDir;

TEST(AmassExport, RoundTripThroughLoadAmassGivesTheSameJoints) {
  TempDir dir;
  const Motion m = RandomSmplMotion(30, 120.0, 11);
  const std::string path = dir / "take.npz";
  WriteAmassNpz(path, m);
  const AmassSequence s = LoadAmass(path);
  EXPECT_EQ(s.gender, "neutral");
  EXPECT_EQ(s.betas, std::vector<double>(16, 0.0));
  EXPECT_DOUBLE_EQ(s.source_fps, 120.0);
  ASSERT_EQ(s.motion.num_frames, 30u);
  EXPECT_DOUBLE_EQ(s.motion.fps, 120.0);
  const std::vector<Vec3> a = test::JointPositions(m), b = test::JointPositions(s.motion);
  ASSERT_EQ(a.size(), b.size());
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, (a[i] - b[i]).norm());
  EXPECT_LT(worst, 1e-6);
  for (std::size_t i = 0; i < m.rotations.size(); ++i)
    EXPECT_LT((m.rotations[i] - s.motion.rotations[i]).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(AmassExport, KnownValuesOfTheZUpConversion) {
  Motion m = RandomSmplMotion(2, 60.0, 12);
  m.rotations[0] = Mat3::Identity();  // upright, facing +Z in the Y-up world
  m.translations[0] = Vec3(0.5, 1.0, -2.0);
  const NpzArchive npz = MotionToAmass(m);
  const NpyArray& poses = npz.at("poses");
  ASSERT_EQ(poses.shape, (std::vector<std::size_t>{2, 66}));
  EXPECT_EQ(poses.type, NpyType::kFloat64);
  const std::vector<double> p = poses.ToDoubles();
  // AMASS's upright body: +90 degrees about X (C^T with C = -90 degrees about X).
  EXPECT_NEAR(p[0], kPi / 2, 1e-12);
  EXPECT_NEAR(p[1], 0.0, 1e-12);
  EXPECT_NEAR(p[2], 0.0, 1e-12);
  // Joint 5's local rotation is carried over unchanged.
  const Vec3 aa5 = MatrixToAxisAngle(m.rotations[5]);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(p[15 + k], aa5[k], 1e-12);
  // Y-up (x, y, z) is Z-up (x, -z, y); trans = pelvis - J0.
  const std::vector<double> t = npz.at("trans").ToDoubles();
  const Vec3 j0 = Smpl22().offsets[0];
  EXPECT_NEAR(t[0], 0.5 - j0.x(), 1e-12);
  EXPECT_NEAR(t[1], 2.0 - j0.y(), 1e-12);
  EXPECT_NEAR(t[2], 1.0 - j0.z(), 1e-12);
  EXPECT_EQ(npz.at("mocap_framerate").ToScalar(), 60.0);
  EXPECT_EQ(npz.at("mocap_framerate").ndim(), 0u);
  // A BVH's rounded Frame Time (0.0083333 s: 120.00048 fps) is written as 120; a rate that is
  // not nearly whole stays as it is.
  Motion bvh_rate = m;
  bvh_rate.fps = 1.0 / 0.0083333;
  EXPECT_EQ(MotionToAmass(bvh_rate).at("mocap_framerate").ToScalar(), 120.0);
  bvh_rate.fps = 29.97;
  EXPECT_EQ(MotionToAmass(bvh_rate).at("mocap_framerate").ToScalar(), 29.97);
  EXPECT_EQ(npz.at("gender").descr(), "<U7");
  EXPECT_EQ(npz.at("betas").shape, std::vector<std::size_t>{16});
}

TEST(AmassExport, SmplHColumnsAreZeroPastTheBody) {
  TempDir dir;
  const Motion m = RandomSmplMotion(3, 30.0, 13);
  AmassExportOptions o;
  o.pose_columns = 156;
  WriteAmassNpz(dir / "h.npz", m, o);
  const NpyArray poses = ReadNpz(dir / "h.npz").at("poses");
  ASSERT_EQ(poses.shape, (std::vector<std::size_t>{3, 156}));
  const std::vector<double> p = poses.ToDoubles();
  for (std::size_t f = 0; f < 3; ++f)
    for (std::size_t k = 66; k < 156; ++k) EXPECT_EQ(p[f * 156 + k], 0.0);
  const std::vector<Vec3> a = test::JointPositions(m),
                          b = test::JointPositions(LoadAmass(dir / "h.npz").motion);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_LT((a[i] - b[i]).norm(), 1e-6);
  o.pose_columns = 70;
  EXPECT_THROW(MotionToAmass(m, o), Error);
}

TEST(AmassExport, RejectsNonSmplAndMalformedMotionsAndKeepsTheOldFile) {
  TempDir dir;
  const std::string path = dir / "keep.npz";
  { std::ofstream(path) << "old"; }
  Motion m = RandomSmplMotion(3, 30.0, 14);
  Motion other = m;
  other.skeleton.parents[4] = 2;  // valid tree, not SMPL's
  EXPECT_THROW(WriteAmassNpz(path, other), Error);
  Motion bad = m;
  bad.translations[0].x() = INFINITY;
  EXPECT_THROW(WriteAmassNpz(path, bad), Error);
  EXPECT_THROW(WriteAmassNpz(dir / "missing/dir/x.npz", m), Error);
  EXPECT_EQ(test::Slurp(path), "old");
}

TEST(AmassExport, ReadMotionFileByExtension) {
  TempDir dir;
  const Motion m = RandomSmplMotion(8, 120.0, 15);
  WriteAmassNpz(dir / "a.NPZ", m);
  const Motion n = ReadMotionFile(dir / "a.NPZ", 60.0);  // every 2nd frame
  EXPECT_EQ(n.num_frames, 4u);
  EXPECT_DOUBLE_EQ(n.fps, 60.0);
  BvhWriteOptions o;
  o.precision = 17;
  WriteBvh(dir / "a.bvh", m, o);
  const Motion b = ReadMotionFile(dir / "a.bvh");
  EXPECT_EQ(b.num_frames, 8u);
  EXPECT_EQ(b.skeleton.names, Smpl22().names);  // the BVH's depth-first order undone
  EXPECT_TRUE(IsSmpl22Skeleton(b.skeleton));
  const std::vector<Vec3> pa = test::JointPositions(m), pb = test::JointPositions(b);
  for (std::size_t i = 0; i < pa.size(); ++i) EXPECT_LT((pa[i] - pb[i]).norm(), 1e-9);
  EXPECT_EQ(ReadBvhMotion(dir / "a.bvh").skeleton.names[2], "left_knee");  // as in the file
  Motion not_smpl = m;
  not_smpl.skeleton.names[3] = "chest";
  Motion untouched;
  EXPECT_FALSE(ReorderToSmpl22(not_smpl, &untouched));
  EXPECT_EQ(untouched.num_frames, 0u);
  EXPECT_THROW(ReadMotionFile(dir / "a.txt"), Error);
  EXPECT_EQ(FileExtension("/x.y/z"), "");
  EXPECT_EQ(FileExtension("a/b.GLB"), ".glb");
  EXPECT_TRUE(IsSmpl22Skeleton(Smpl22()));
}

}  // namespace
}  // namespace ap
