// Retargeting real takes of every source rig onto SMPL-22: bones point where the source's do,
// head and wrist orientations carry over up to a constant offset, left stays left, feet reach
// the floor when the source's do.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "io/bvh.h"
#include "offline/retarget.h"

namespace ap {
namespace {

constexpr int kJoints = smpl::kNumJoints;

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
  // branches, whose directions are fixed by each rig's joint placement, and the trunk and neck,
  // which follow the line to the head) match exactly where
  // the source has no joints in between (Bandai, CMU Daz) and within a degree where it has
  // (CMU-31's LHipJoint, Neck1).
  double chain_sum = 0;
  std::size_t chain_n = 0;
  for (std::size_t f = 0; f < F; ++f)
    for (int k = 1; k < kJoints; ++k) {
      const int p = Smpl22().parents[k];
      if (idx[k] < 0 || idx[p] < 0 || k == 1 || k == 2 || k == 13 || k == 14) continue;
      if (p == 0 || p == 3 || p == 6 || p == 9 || p == 12) continue;  // trunk: the line to the head
      const Vec3 a = Pt[f * kJoints + k] - Pt[f * kJoints + p],
                 b = Ps[f * J + idx[k]] - Ps[f * J + idx[p]];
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
  EXPECT_LT(q.mean_bone_angle_deg, 15.0);  // hips, collars and the trunk differ by rig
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
      const Vec3 t = Pt[f * kJoints + k] - Pt[f * kJoints];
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
    const double foot = std::min(Pt[f * kJoints + 10].y(), Pt[f * kJoints + 11].y());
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
  const std::string dir = test::ScratchDir().path();
  const std::string good = dir + "/map.json", bad = dir + "/bad.json", worse = dir + "/worse.json";
  FILE* f = std::fopen(good.c_str(), "w");
  std::string body = "{\"name\": \"mine\", \"joints\": {";
  const JointMap b = JointMap::BuiltIn("bandai");
  bool first = true;
  for (int k = 0; k < kJoints; ++k) {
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

// A map with left and right swapped was accepted, and its bone error was even lower (1.00 deg
// against 3.06 for the right map on 01_01): it is refused, for the legs and for the arms alone.
TEST(Retarget, RefusesAMirroredJointMap) {
  const std::string path = Resolve("/usr/share/assimp/models/BVH/01_01.bvh");
  ASSERT_TRUE(std::filesystem::exists(path)) << path;
  const Motion src = ReadBvhMotion(path);
  const JointMap right = JointMap::BuiltIn("cmu-31");
  EXPECT_NO_THROW(Retarget(src, right));
  auto swapped = [&](std::initializer_list<std::pair<int, int>> pairs) {
    JointMap m = right;
    for (auto [l, r] : pairs) std::swap(m.source[l], m.source[r]);
    return m;
  };
  const JointMap all =
      swapped({{1, 2}, {4, 5}, {7, 8}, {10, 11}, {13, 14}, {16, 17}, {18, 19}, {20, 21}});
  const JointMap arms = swapped({{13, 14}, {16, 17}, {18, 19}, {20, 21}});
  for (const auto& [map, words] :
       {std::pair{all, "looks mirrored"}, std::pair{arms, "arms' left and right are swapped"}}) {
    try {
      Retarget(src, map);
      ADD_FAILURE() << "accepted a mirrored map (" << words << ")";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  }
}

TEST(Retarget, RejectsAMapNamingMissingJoints) {
  Motion m = test::RestMotion(1, 30);  // SMPL-22 has none of Bandai's names
  EXPECT_THROW(Retarget(m, JointMap::BuiltIn("bandai")), Error);
  EXPECT_EQ(JointMap::Detect(m.skeleton).name, "smpl");
  m.skeleton.names[0] = "root";  // no built-in map fits any more
  EXPECT_THROW(JointMap::Detect(m.skeleton), Error);
}

// The same motion on a rig whose joint frames are each turned by a constant random rotation of
// up to `max_deg` (how real rigs differ: T- or A-pose, palms forward or down, bone-aligned axes):
// G'_j = G_j C_j, L'_j = C_parent^T L_j C_j, OFFSET'_j = C_parent^T OFFSET_j. World motion is
// unchanged.
Motion ReRig(const Motion& m, double max_deg, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(0.0, Deg2Rad(max_deg));
  const int J = m.num_joints();
  std::vector<Mat3> C(static_cast<std::size_t>(J));
  for (auto& c : C) {
    const Vec3 axis = Vec3(g(rng), g(rng), g(rng)).normalized();
    c = Eigen::AngleAxisd(u(rng), axis).toRotationMatrix();
  }
  Motion out = m;
  for (int j = 0; j < J; ++j) {
    const int p = m.skeleton.parents[static_cast<std::size_t>(j)];
    const Mat3 Cp = p < 0 ? Mat3::Identity() : C[static_cast<std::size_t>(p)];
    out.skeleton.offsets[static_cast<std::size_t>(j)] =
        Cp.transpose() * m.skeleton.offsets[static_cast<std::size_t>(j)];
    for (std::size_t f = 0; f < m.num_frames; ++f) {
      const std::size_t i = f * static_cast<std::size_t>(J) + static_cast<std::size_t>(j);
      out.rotations[i] = Cp.transpose() * m.rotations[i] * C[static_cast<std::size_t>(j)];
      out.translations[i] = Cp.transpose() * m.translations[i];
    }
  }
  return out;
}

// Mean over frames and joints of the pelvis-relative position difference (m) and of the local
// rotation angle difference (deg) of two SMPL-22 motions of the same length.
std::pair<double, double> Difference(const Motion& a, const Motion& b) {
  std::vector<Vec3> pa, pb;
  a.GlobalPose(nullptr, &pa);
  b.GlobalPose(nullptr, &pb);
  double dp = 0, dr = 0;
  for (std::size_t f = 0; f < a.num_frames; ++f)
    for (int k = 0; k < kJoints; ++k) {
      const std::size_t i = f * kJoints + static_cast<std::size_t>(k);
      dp += ((pa[i] - pa[f * kJoints]) - (pb[i] - pb[f * kJoints])).norm();
      dr += Rad2Deg(MatrixToAxisAngle(Mat3(a.rotations[i].transpose() * b.rotations[i])).norm());
    }
  const double n = static_cast<double>(a.num_frames * kJoints);
  return {dp / n, dr / n};
}

struct RigCase {
  const char* path;
  double fps_override;
};

class ReRigInvariance : public ::testing::TestWithParam<RigCase> {};

Motion LoadSource(const RigCase& c) {
  BvhReadOptions o;
  o.fps_override = c.fps_override;
  return ReadBvhMotion(Resolve(c.path), o);
}

// Turning every joint frame of the source rig by up to 90 deg (three seeds) changes neither the
// retargeted positions nor the local rotations: the SMPL frames come from the geometry.
TEST_P(ReRigInvariance, TurnedJointFramesGiveTheSameTake) {
  const std::string path = Resolve(GetParam().path);
  ASSERT_TRUE(std::filesystem::exists(path)) << path << " missing (run make data)";
  const Motion src = LoadSource(GetParam());
  const JointMap map = JointMap::Detect(src.skeleton);
  const Motion base = Retarget(src, map).motion;
  for (unsigned seed : {1u, 2u, 3u}) {
    const Motion turned = Retarget(ReRig(src, 90.0, seed), map).motion;
    const auto [dp, dr] = Difference(base, turned);
    std::printf("[ re-rig ] %-50s seed %u: positions %.2e cm, local rotations %.2e deg\n",
                GetParam().path, seed, 100 * dp, dr);
    EXPECT_LT(dp, 0.005) << "seed " << seed;
    EXPECT_LT(dr, 3.0) << "seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Sources, ReRigInvariance,
    ::testing::Values(RigCase{"bandai-namco/dataset-1/dataset-1_walk_active_001.bvh", 0},
                      RigCase{"cmu-subset/salsa/01.bvh", 60},
                      RigCase{"/usr/share/assimp/models/BVH/01_01.bvh", 0}));

// An SMPL-22 take already in SMPL's frames (as `convert` writes an AMASS sequence to BVH, every
// joint mapped by the "smpl" map) keeps its rotations exactly; with its frames estimated, a
// turned rig of it gives the same take as the unturned one.
TEST(Retarget, SmplFramesComeBackOnAnyRig) {
  const std::string path = Resolve("/usr/share/assimp/models/BVH/01_01.bvh");
  ASSERT_TRUE(std::filesystem::exists(path)) << path;
  const Motion smpl = Retarget(ReadBvhMotion(path), JointMap::BuiltIn("cmu-31")).motion;
  const JointMap map = JointMap::Detect(smpl.skeleton);
  ASSERT_EQ(map.name, "smpl");
  const auto [dp, dr] = Difference(smpl, Retarget(smpl, map).motion);
  std::printf("[ smpl ] SMPL frames in: positions %.1e cm, local rotations %.1e deg\n", 100 * dp,
              dr);
  EXPECT_LT(dp, 1e-9);
  EXPECT_LT(dr, 1e-9);
  RetargetOptions o;
  o.estimate_frames = true;
  const Motion estimated = Retarget(smpl, map, o).motion;
  for (unsigned seed : {4u, 5u}) {
    const auto [tp, tr] = Difference(estimated, Retarget(ReRig(smpl, 90.0, seed), map).motion);
    std::printf("[ smpl ] turned rig, seed %u: positions %.2e cm, local rotations %.2e deg\n", seed,
                100 * tp, tr);
    EXPECT_LT(tp, 1e-5);
    EXPECT_LT(tr, 1e-3);
  }
}

// An SMPL take (ShapedSmplTake) as `avatarposer convert` writes it, through the project's BVH
// writer with its defaults, and read back as `avatarposer retarget` reads it.
Motion ThroughBvh(const Motion& m, const std::string& name) {
  const std::string path = test::ScratchDir().path() + "/" + name + ".bvh";
  WriteBvh(path, m);
  return ReadBvhMotion(path);
}

// The same take turned as a whole: the root's rotation and path turned by `world`.
Motion TurnedTake(Motion m, const Mat3& world) {
  for (std::size_t f = 0; f < m.num_frames; ++f) {
    m.rotations[f * kJoints] = world * m.rotations[f * kJoints];
    m.translations[f * kJoints] = world * m.translations[f * kJoints];
  }
  return m;
}

double RotationDeg(const Mat3& a, const Mat3& b) {
  return Rad2Deg(MatrixToAxisAngle(Mat3(a.transpose() * b)).norm());
}

// Mean and largest angle between the local rotations of two SMPL-22 motions.
std::pair<double, double> RotationError(const Motion& a, const Motion& b) {
  double sum = 0, max = 0;
  for (std::size_t i = 0; i < a.rotations.size(); ++i) {
    const double d = RotationDeg(a.rotations[i], b.rotations[i]);
    sum += d;
    max = std::max(max, d);
  }
  return {sum / static_cast<double>(a.rotations.size()), max};
}

// BVH text keeps 6 significant digits of each Euler angle in degrees, at most 0.5e-3 deg off for
// angles of 100 deg or more: with three per joint, a rotation read back is within 1.5e-3 deg.
constexpr double kBvhRotationDeg = 1.5e-3;

// Issue 32: an SMPL take written to BVH and read back through the "smpl" map kept its positions
// but its rotations changed by 15-23 deg (the frames were estimated from the take's mean pose).
// A rig that is SMPL-22 in SMPL's rest pose, whatever its bone lengths and with bones turned by
// a few degrees as body shapes turn them, keeps its frames: the rotations come back within BVH
// text precision, the positions are the same rotations on SMPL's body, also when the take is
// turned as a whole.
TEST(Retarget, AnSmplTakeKeepsItsRotations) {
  const Mat3 yaw = AxisRotation(1, Deg2Rad(130)), tipped = AxisRotation(0, Deg2Rad(-90)) * yaw;
  const struct {
    const char* name;
    double bone_turn_deg;
    Mat3 world;
  } cases[] = {
      {"plain", 0, Mat3::Identity()}, {"yawed", 0, yaw}, {"tipped", 0, tipped}, {"shape", 4, yaw}};
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const Motion truth = TurnedTake(test::ShapedSmplTake(240, 60, 7, c.bone_turn_deg), c.world);
    const Motion src = ThroughBvh(truth, c.name);
    const JointMap map = JointMap::BuiltIn("smpl");
    const RetargetResult r = Retarget(src, map);
    EXPECT_EQ(r.frames, RetargetResult::Frames::kKept);
    EXPECT_LT(r.rest.deg, c.bone_turn_deg + 1e-3);
    EXPECT_TRUE(r.undetermined.empty());
    for (const Mat3& c_k : r.offset) EXPECT_TRUE(c_k.isIdentity(0));
    const auto [mean, max] = RotationError(r.motion, truth);
    EXPECT_LT(max, kBvhRotationDeg);
    // Exactly the rotations read from the file (ReadBvhMotion keeps the file's depth-first order).
    double from_file = 0;
    for (std::size_t f = 0; f < src.num_frames; ++f)
      for (int k = 0; k < kJoints; ++k)
        from_file = std::max(
            from_file,
            RotationDeg(r.motion.rotations[f * kJoints + k],
                        src.rotations[f * kJoints + src.skeleton.Find(Smpl22().names[k])]));
    EXPECT_LT(from_file, 1e-9);
    // Positions: those rotations on SMPL's body, the root's path scaled by the height ratio,
    // lifted to the floor by one constant.
    Motion expected = truth;
    expected.skeleton = Smpl22();
    for (std::size_t f = 0; f < truth.num_frames; ++f)
      for (int k = 0; k < kJoints; ++k)
        expected.translations[f * kJoints + k] =
            k == 0 ? r.unit_scale * r.height_ratio * truth.translations[f * kJoints]
                   : Smpl22().offsets[k];
    const std::vector<Vec3> pe = test::JointPositions(expected),
                            pr = test::JointPositions(r.motion);
    const Vec3 lift = pr[0] - pe[0];
    EXPECT_LT(std::abs(lift.x()) + std::abs(lift.z()), 1e-5);
    double position = 0;
    for (std::size_t i = 0; i < pe.size(); ++i)
      position = std::max(position, (pr[i] - pe[i] - lift).norm());
    EXPECT_LT(position, 1e-4);
    // Frames estimated on request (what every SMPL take got before), and for a rig of these takes.
    RetargetOptions o;
    o.estimate_frames = true;
    const RetargetResult est = Retarget(src, map, o);
    EXPECT_EQ(est.frames, RetargetResult::Frames::kEstimated);
    const auto [est_mean, est_max] = RotationError(est.motion, truth);
    for (const Mat3& c_k : EstimateRigOffsets({src}, map)) EXPECT_TRUE(c_k.isIdentity(0));
    std::printf(
        "[ smpl take ] %-6s rest %.2f deg from SMPL's; rotations kept: mean %.1e, max %.1e deg "
        "(positions %.1e m); estimated (--estimate-frames, as before): mean %.2f, max %.1f deg\n",
        c.name, r.rest.deg, mean, max, position, est_mean, est_max);
  }
}

// A rig that is not SMPL's rest pose (the same take with every joint frame turned by up to 90
// deg, offsets included) still has its frames estimated, as before: it gives what estimating the
// unturned take gives, and says what the geometry left to the mean pose.
TEST(Retarget, AnotherRigStillHasItsFramesEstimated) {
  const Motion src = ThroughBvh(test::ShapedSmplTake(240, 60, 8), "rig");
  const JointMap map = JointMap::BuiltIn("smpl");
  RetargetOptions o;
  o.estimate_frames = true;
  const Motion estimated = Retarget(src, map, o).motion;
  for (unsigned seed : {11u, 12u}) {
    const Motion turned = ReRig(src, 90.0, seed);
    EXPECT_GT(MeasureSmplRest(turned.skeleton, map).deg, kSmplRestToleranceDeg);
    const RetargetResult r = Retarget(turned, map);
    EXPECT_EQ(r.frames, RetargetResult::Frames::kEstimated);
    const auto [dp, dr] = Difference(estimated, r.motion);
    std::printf(
        "[ smpl take ] turned rig, seed %u: estimated, %.2e cm, %.2e deg from the forced "
        "estimate\n",
        seed, 100 * dp, dr);
    EXPECT_LT(dp, 1e-5);
    EXPECT_LT(dr, 1e-3);
    // The roll of the spine, neck and collars and the frames of toes, head and wrists are
    // always the rule's in this rig (it has no finger, toe or eye joints); the limbs' hinges
    // bend enough to be the geometry's.
    std::vector<std::string> notes;
    for (const UndeterminedRotation& u : r.undetermined) notes.push_back(u.what);
    auto noted = [&](int k) {
      return std::any_of(r.undetermined.begin(), r.undetermined.end(),
                         [&](const UndeterminedRotation& u) { return u.joint == k; });
    };
    for (int k : {smpl::kSpine1, smpl::kNeck, smpl::kLeftFoot, smpl::kHead, smpl::kRightWrist})
      EXPECT_TRUE(noted(k)) << Smpl22().names[k];
    for (int k : {smpl::kLeftHip, smpl::kLeftKnee, smpl::kLeftShoulder, smpl::kRightElbow})
      EXPECT_FALSE(noted(k)) << Smpl22().names[k];
  }
}

// Arms straight all through leave the elbow hinge, so the twist of upper arm and forearm, to the
// take's mean pose: the report says so, naming the elbow.
TEST(Retarget, StraightArmsAreReportedUndetermined) {
  const Motion src = ThroughBvh(test::ShapedSmplTake(240, 60, 9, 0, true), "straight");
  RetargetOptions o;
  o.estimate_frames = true;
  const RetargetResult r = Retarget(src, JointMap::BuiltIn("smpl"), o);
  for (int k : {smpl::kLeftShoulder, smpl::kLeftElbow, smpl::kRightShoulder, smpl::kRightElbow}) {
    const auto u = std::find_if(r.undetermined.begin(), r.undetermined.end(),
                                [&](const UndeterminedRotation& n) { return n.joint == k; });
    ASSERT_NE(u, r.undetermined.end()) << Smpl22().names[k];
    std::printf("[ straight arms ] %s\n", u->what.c_str());
    EXPECT_TRUE(u->twist);
    EXPECT_EQ(u->free_axes, 1);
    EXPECT_GT(u->rule_share, 0.5);
    const std::string elbow = k % 2 == 0 ? "left_elbow" : "right_elbow";
    EXPECT_NE(u->what.find("twist about its bone, for the " + elbow + " hardly bends"),
              std::string::npos)
        << u->what;
  }
  // Kept frames leave nothing to the rule.
  EXPECT_TRUE(Retarget(src, JointMap::BuiltIn("smpl")).undetermined.empty());
}

TEST(Retarget, RigFramesCannotAlsoBeEstimated) {
  const Motion src = test::ShapedSmplTake(20, 60, 10);
  std::array<Mat3, 22> given;
  given.fill(Mat3::Identity());
  RetargetOptions o;
  o.rig_offsets = &given;
  EXPECT_EQ(Retarget(src, JointMap::BuiltIn("smpl"), o).frames, RetargetResult::Frames::kGiven);
  o.estimate_frames = true;
  try {
    Retarget(src, JointMap::BuiltIn("smpl"), o);
    FAIL() << "accepted rig_offsets with estimate_frames";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot also be estimated"), std::string::npos)
        << e.what();
  }
}

// SMPL's convention on a real Bandai Namco walk: the thighs are not twisted about their bones
// (the rig's own frames have 140-180 deg there) and the knees bend about +X.
TEST(Retarget, BandaiWalkIsInSmplConvention) {
  const std::string path = Resolve("bandai-namco/dataset-1/dataset-1_walk_active_001.bvh");
  ASSERT_TRUE(std::filesystem::exists(path)) << path << " missing (run make data)";
  const Motion src = ReadBvhMotion(path);
  const RetargetResult r = Retarget(src, JointMap::BuiltIn("bandai"));
  const RetargetReport q = EvaluateRetarget(src, r);
  std::printf("[ convention ] thigh twist %.1f deg, hinge axis error %.1f deg\n", q.thigh_twist_deg,
              q.hinge_axis_error_deg);
  EXPECT_LT(q.thigh_twist_deg, 15.0);
  EXPECT_LT(q.hinge_axis_error_deg, 15.0);
  // The knees flex forward: the median knee rotation is about +X by a positive angle.
  for (int knee : {smpl::kLeftKnee, smpl::kRightKnee}) {
    std::vector<double> about_x;
    for (std::size_t f = 0; f < r.motion.num_frames; ++f)
      about_x.push_back(MatrixToAxisAngle(r.motion.rotations[f * kJoints + knee]).x());
    std::sort(about_x.begin(), about_x.end());
    EXPECT_GT(about_x[about_x.size() / 2], Deg2Rad(5.0)) << Smpl22().names[knee];
  }
}

}  // namespace
}  // namespace ap
