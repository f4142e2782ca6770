// Retargeting real takes of every source rig onto SMPL-22: bones point where the source's do,
// head and wrist orientations carry over up to a constant offset, left stays left, feet reach
// the floor when the source's do.
#include <gtest/gtest.h>

#include <filesystem>

#include "core/bvh.h"
#include "core/error.h"
#include "offline/retarget.h"

namespace ap {
namespace {

struct Case {
  const char* path;  // relative to AP_DATA_DIR unless absolute
  const char* map;
  double fps_override;
};

std::string Resolve(const char* p) {
  return p[0] == '/' ? std::string(p) : std::string(AP_DATA_DIR) + "/" + p;
}

class RetargetData : public ::testing::TestWithParam<Case> {};

// Forward direction of a source body, from its own geometry (not its joint names): toes in
// front of the ankles, or the eyes in front of the head.
Vec3 SourceForward(const Motion& m, const std::vector<Vec3>& P, std::size_t f) {
  const Skeleton& s = m.skeleton;
  const std::size_t J = s.names.size();
  auto pos = [&](const char* name) { return P[f * J + s.Find(name)]; };
  Vec3 fwd;
  if (s.Find("leftEye") >= 0) {
    fwd = 0.5 * (pos("leftEye") + pos("rightEye")) - pos("head");
  } else if (s.Find("Toes_L") >= 0) {
    fwd = pos("Toes_L") - pos("Foot_L") + pos("Toes_R") - pos("Foot_R");
  } else {
    fwd = pos("LeftToeBase") - pos("LeftFoot") + pos("RightToeBase") - pos("RightFoot");
  }
  fwd.y() = 0;
  return fwd.normalized();
}

TEST_P(RetargetData, BonesTrackersSidesAndFloor) {
  const Case c = GetParam();
  const std::string path = Resolve(c.path);
  ASSERT_TRUE(std::filesystem::exists(path)) << path << " missing (run make data)";
  BvhReadOptions o;
  o.fps_override = c.fps_override;
  const Motion src = ReadBvhMotion(path, o);
  const JointMap map = JointMap::Detect(src.skeleton);
  EXPECT_EQ(map.name, c.map);
  const RetargetResult r = Retarget(src, map);
  const RetargetReport q = EvaluateRetarget(src, r);

  std::vector<Mat3> Gs, Gt;
  std::vector<Vec3> Ps, Pt;
  src.GlobalPose(&Gs, &Ps);
  r.motion.GlobalPose(&Gt, &Pt);
  const std::size_t F = src.num_frames, J = src.skeleton.names.size();
  const auto& idx = r.source_index;

  // Bones driven by a joint's own rotation (every bone but the pelvis->hip and chest->collar
  // branches, whose directions are fixed by each rig's joint placement) match exactly where
  // the source has no joints in between (Bandai, CMU Daz) and within a degree where it has
  // (CMU-31's LHipJoint, Neck1).
  double chain_sum = 0;
  std::size_t chain_n = 0;
  for (std::size_t f = 0; f < F; ++f)
    for (int k = 1; k < 22; ++k) {
      const int p = Smpl22().parents[k];
      if (idx[k] < 0 || idx[p] < 0 || k == 1 || k == 2 || k == 13 || k == 14) continue;
      const Vec3 a = Pt[f * 22 + k] - Pt[f * 22 + p], b = Ps[f * J + idx[k]] - Ps[f * J + idx[p]];
      if (b.norm() < 1e-6) continue;  // a zero-length source bone has no direction
      chain_sum += Rad2Deg(std::atan2(a.cross(b).norm(), a.dot(b)));
      ++chain_n;
    }
  const double chain_mean = chain_sum / static_cast<double>(chain_n);
  std::printf(
      "[ retarget ] %-45s map %-7s frames %5zu  bone error: all %.2f deg (max %.1f), "
      "chain bones %.3f deg; tracker offset drift %.1e deg\n",
      c.path, map.name.c_str(), F, q.mean_bone_angle_deg, q.max_bone_angle_deg, chain_mean,
      q.max_tracker_offset_drift_deg);
  EXPECT_LT(chain_mean, 1.0);
  EXPECT_LT(q.mean_bone_angle_deg, 12.0);
  EXPECT_LT(q.max_tracker_offset_drift_deg, 1e-6);

  // Left stays left: the source's left-named joints are on its geometric left, and the SMPL
  // left joints follow them (not the right ones).
  const double scale = r.unit_scale * r.height_ratio;
  double src_left_ok = 0, tgt_follow_ok = 0;
  for (std::size_t f = 0; f < F; ++f) {
    const Vec3 left = Vec3::UnitY().cross(SourceForward(src, Ps, f));
    const Vec3 pelvis_s = Ps[f * J + idx[0]];
    if ((Ps[f * J + idx[smpl::kLeftHip]] - Ps[f * J + idx[smpl::kRightHip]]).dot(left) > 0)
      ++src_left_ok;
    double same = 0, mirrored = 0;
    for (int k : {16, 18, 20, 4, 7}) {
      const int m = k + 1;  // the right-side twin
      const Vec3 t = Pt[f * 22 + k] - Pt[f * 22];
      same += (t - scale * (Ps[f * J + idx[k]] - pelvis_s)).norm();
      mirrored += (t - scale * (Ps[f * J + idx[m]] - pelvis_s)).norm();
    }
    if (same < mirrored) ++tgt_follow_ok;
  }
  EXPECT_GT(src_left_ok, 0.8 * static_cast<double>(F));  // feet turn in kicks
  EXPECT_GT(tgt_follow_ok, 0.95 * static_cast<double>(F));

  // Feet touch the floor when the source's do: in the frames where the source's lowest foot
  // is at its lowest (within 2 cm of its 5th percentile), SMPL's lowest foot is near y = 0.
  const bool toes = idx[smpl::kLeftFoot] >= 0;
  const int fl = toes ? smpl::kLeftFoot : smpl::kLeftAnkle, fr = fl + 1;
  std::vector<double> low(F);
  for (std::size_t f = 0; f < F; ++f)
    low[f] = std::min(Ps[f * J + idx[fl]].y(), Ps[f * J + idx[fr]].y()) * scale;
  std::vector<double> sorted = low;
  std::sort(sorted.begin(), sorted.end());
  const double contact = sorted[F / 20] + 0.02;
  double n_contact = 0, n_on_floor = 0;
  for (std::size_t f = 0; f < F; ++f) {
    if (low[f] > contact) continue;
    ++n_contact;
    const double foot = std::min(Pt[f * 22 + 10].y(), Pt[f * 22 + 11].y());
    if (foot > -0.02 && foot < 0.10) ++n_on_floor;
  }
  EXPECT_GT(n_on_floor, 0.9 * n_contact) << n_on_floor << " of " << n_contact;
}

INSTANTIATE_TEST_SUITE_P(
    Sources, RetargetData,
    ::testing::Values(
        Case{"bandai-namco/dataset-1/dataset-1_walk_active_001.bvh", "bandai", 0},
        Case{"bandai-namco/dataset-1/dataset-1_kick_normal_001.bvh", "bandai", 0},
        Case{"bandai-namco/dataset-2/dataset-2_raise-up-both-hands_active_001.bvh", "bandai", 0},
        Case{"bandai-namco/dataset-2/dataset-2_walk-turn-left_normal_001.bvh", "bandai", 0},
        Case{"cmu-subset/salsa/01.bvh", "cmu-daz", 60},
        Case{"cmu-subset/martial/03.bvh", "cmu-daz", 0},
        Case{"/usr/share/assimp/models/BVH/01_01.bvh", "cmu-31", 0},
        Case{"/usr/share/assimp/models/BVH/01_03.bvh", "cmu-31", 0}));

TEST(JointMap, JsonFileAndErrors) {
  const std::string dir = ::testing::TempDir();
  const std::string good = dir + "/map.json", bad = dir + "/bad.json", worse = dir + "/worse.json";
  FILE* f = std::fopen(good.c_str(), "w");
  std::string body = "{\"name\": \"mine\", \"joints\": {";
  const JointMap b = JointMap::BuiltIn("bandai");
  bool first = true;
  for (int k = 0; k < 22; ++k) {
    if (b.source[k].empty()) continue;
    body +=
        std::string(first ? "" : ",") + "\"" + Smpl22().names[k] + "\": \"" + b.source[k] + "\"";
    first = false;
  }
  body += "}}";
  std::fputs(body.c_str(), f);
  std::fclose(f);
  const JointMap m = JointMap::Resolve(good);
  EXPECT_EQ(m.name, "mine");
  EXPECT_EQ(m.source, b.source);
  f = std::fopen(bad.c_str(), "w");
  std::fputs("{\"joints\": {\"pelvis\": \"Hips\", \"tail\": \"T\"}}", f);
  std::fclose(f);
  try {
    JointMap::FromJsonFile(bad);
    FAIL() << "accepted an unknown joint";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("\"tail\" is not an SMPL-22 joint"), std::string::npos);
  }
  f = std::fopen(worse.c_str(), "w");
  std::fputs("{\"joints\": {\"pelvis\": \"Hips\"}}", f);
  std::fclose(f);
  EXPECT_THROW(JointMap::FromJsonFile(worse), Error);  // required joints unmapped
  EXPECT_THROW(JointMap::FromJsonFile(dir + "/missing.json"), Error);
  EXPECT_THROW(JointMap::BuiltIn("nope"), Error);
}

TEST(Retarget, RejectsAMapNamingMissingJoints) {
  Motion m;
  m.skeleton = Smpl22();  // has none of Bandai's names
  m.num_frames = 1;
  m.fps = 30;
  m.rotations.assign(22, Mat3::Identity());
  m.translations = m.skeleton.offsets;
  EXPECT_THROW(Retarget(m, JointMap::BuiltIn("bandai")), Error);
  EXPECT_THROW(JointMap::Detect(m.skeleton), Error);
}

}  // namespace
}  // namespace ap
