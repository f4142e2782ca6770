// The length unit of a BVH file that does not say (GuessBvhUnit): the SMPL-22 body in metres,
// centimetres, millimetres and inches, a CMU take in the CMU-ASF unit, a rig with a reference
// root on the floor; the rest size that decides it; a frame drawn with its End Sites and
// without the reference root (RenderSkeletonFromBvh); ReadMotionFile's guessed scale.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "io/bvh.h"
#include "io/export.h"
#include "viz/render.h"

namespace ap {
namespace {

const char* kCmuTake = "/usr/share/assimp/models/BVH/01_01.bvh";

// The SMPL-22 rest pose as a one-frame BVH in a unit of `metres` per unit.
BvhFile SmplIn(double metres) {
  const Motion m = test::RestMotion(1);
  BvhWriteOptions o;
  o.scale = 1.0 / metres;
  return ParseBvh(FormatBvh(m, o));
}

TEST(BvhUnit, TheUnitThatMakesABodyOfHumanSize) {
  for (const auto& [name, metres] :
       {std::pair<std::string, double>{"m", 1.0}, {"cm", 0.01}, {"mm", 0.001}, {"inch", 0.0254}}) {
    const BvhFile b = SmplIn(metres);
    EXPECT_EQ(GuessBvhUnit(b).name, name);
    EXPECT_NEAR(BvhRestExtent(b) * metres, BvhRestExtent(SmplIn(1.0)), 1e-4) << name;
  }
  // SMPL's rest joints span its arms: 1.5 m from wrist to wrist.
  EXPECT_NEAR(BvhRestExtent(SmplIn(1.0)), 1.5, 0.05);
}

TEST(BvhUnit, ACmuTakeIsInTheAsfUnit) {
  if (!std::filesystem::exists(kCmuTake)) GTEST_SKIP() << kCmuTake << " missing";
  const BvhFile b = ReadBvh(kCmuTake);
  const BvhUnit u = GuessBvhUnit(b);
  EXPECT_EQ(std::string(u.name), "cmu-asf");
  EXPECT_NEAR(u.metres, 0.0254 / 0.45, 1e-12);
  // ReadMotionFile with scale 0 guesses the same unit: a body of about 1.5 m, not 26 units.
  const Motion m = ReadMotionFile(kCmuTake, 0, 0);
  const Motion raw = ReadMotionFile(kCmuTake);
  EXPECT_NEAR(m.skeleton.offsets[1].norm(), raw.skeleton.offsets[1].norm() * u.metres, 1e-9);
  EXPECT_NEAR(m.translations[0].y(), raw.translations[0].y() * u.metres, 1e-9);
}

// A rig with a root on the floor under the hips (as Bandai Namco's joint_Root): the root's bone
// is left out of the size and of the picture.
TEST(BvhUnit, AReferenceRootIsLeftOut) {
  const BvhFile b = ParseBvh(R"(HIERARCHY
ROOT Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 0 300 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 140 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 20 0
      }
    }
    JOINT LeftFoot
    {
      OFFSET 10 -90 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 0
      }
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.0166667
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
)");
  EXPECT_TRUE(b.motion.skeleton.HasReferenceRoot());
  EXPECT_FALSE(Smpl22().HasReferenceRoot());
  // Head end site (460) to the foot (210): 250 units, not the 460 from the floor root.
  EXPECT_NEAR(BvhRestExtent(b), 250, 1e-9);
  EXPECT_EQ(std::string(GuessBvhUnit(b).name), "cm");  // 2.5 m is nearer 1.7 m than 0.25 m
  const RenderSkeleton r = RenderSkeletonFromBvh(b, 0, 0.01);
  // Hips, Head, LeftFoot, and the two End Sites; the root dropped, parents re-indexed.
  ASSERT_EQ(r.positions.size(), 5u);
  EXPECT_EQ(r.parents, (std::vector<int>{-1, 0, 0, 1, 2}));
  EXPECT_NEAR((r.positions[3] - Vec3(0, 4.6, 0)).norm(), 0, 1e-9);  // the head's End Site
  EXPECT_THROW(RenderSkeletonFromBvh(b, 1, 1.0), Error);
}

}  // namespace
}  // namespace ap
