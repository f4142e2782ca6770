// AMASS loading and SMPL models: Z-up sequences written with the npz writer are loaded and
// checked against an independent SMPL forward kinematics in the Z-up world followed by the world
// rotation; gender as str and bytes, frame steps, rejection of shape.npz and malformed files; a
// small fake SMPL model.npz gives the joints J_regressor (v_template + shapedirs betas).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <random>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "io/amass.h"
#include "io/npy.h"
#include "io/smpl_model.h"

namespace ap {
namespace {

constexpr int kJoints = smpl::kNumJoints;

namespace fs = std::filesystem;

using test::TempDir;
// Independent rotation of an axis-angle vector (Eigen's AngleAxis, not ap::AxisAngleToMatrix).
Mat3 Rodrigues(double x, double y, double z) {
  const Vec3 v(x, y, z);
  const double angle = v.norm();
  if (angle == 0) return Mat3::Identity();
  return Eigen::AngleAxisd(angle, v / angle).toRotationMatrix();
}

// Z-up to Y-up: y_new = z_old, z_new = -y_old, written out by hand.
Mat3 ZUpToYUp() {
  Mat3 C;
  C << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  return C;
}

using test::AmassArchive;
using test::AmassArrays;
using test::RandomAmassArrays;

// SMPL FK in AMASS's Z-up world: x_j = A_j-chain applied to rest joints, root at J0 + trans.
std::vector<Vec3> ZUpJoints(const AmassArrays& s, std::size_t frame, const Skeleton& skel) {
  const std::vector<Vec3> J = skel.RestPositions();
  const double* p = s.poses.data() + frame * s.width;
  std::vector<Mat3> G(kJoints);
  std::vector<Vec3> x(kJoints);
  for (int j = 0; j < kJoints; ++j) {
    const Mat3 R = Rodrigues(p[3 * j], p[3 * j + 1], p[3 * j + 2]);
    const int parent = skel.parents[j];
    if (parent < 0) {
      G[j] = R;
      x[j] = J[0] + Vec3(s.trans[3 * frame], s.trans[3 * frame + 1], s.trans[3 * frame + 2]);
    } else {
      G[j] = G[parent] * R;
      x[j] = x[parent] + G[parent] * (J[j] - J[parent]);
    }
  }
  return x;
}

double MaxDiff(const Mat3& a, const Mat3& b) { return (a - b).cwiseAbs().maxCoeff(); }

void CheckAgainstFormula(const AmassSequence& seq, const AmassArrays& s, const Skeleton& skel,
                         std::size_t step) {
  const Motion& m = seq.motion;
  ASSERT_EQ(m.num_frames, (s.frames + step - 1) / step);
  ASSERT_EQ(m.num_joints(), kJoints);
  std::vector<Mat3> grot;
  std::vector<Vec3> gpos;
  m.GlobalPose(&grot, &gpos);
  const Mat3 C = ZUpToYUp();
  const Vec3 j0 = skel.RestPositions()[0];
  for (std::size_t f = 0; f < m.num_frames; ++f) {
    const std::size_t src = f * step;
    const double* p = s.poses.data() + src * s.width;
    const Vec3 t(s.trans[3 * src], s.trans[3 * src + 1], s.trans[3 * src + 2]);
    EXPECT_LT(MaxDiff(m.rotations[f * kJoints], C * Rodrigues(p[0], p[1], p[2])), 1e-12);
    EXPECT_LT((m.translations[f * kJoints] - C * (t + j0)).norm(), 1e-12);
    for (int j = 1; j < kJoints; ++j)
      EXPECT_LT(
          MaxDiff(m.rotations[f * kJoints + j], Rodrigues(p[3 * j], p[3 * j + 1], p[3 * j + 2])),
          1e-12);
    const std::vector<Vec3> z = ZUpJoints(s, src, skel);
    for (int j = 0; j < kJoints; ++j)
      EXPECT_LT((gpos[f * kJoints + j] - C * z[j]).norm(), 1e-9) << "frame " << f << " joint " << j;
    // The head in particular, spelled out.
    EXPECT_LT((gpos[f * kJoints + smpl::kHead] - C * z[smpl::kHead]).norm(), 1e-9);
  }
}

TEST(Amass, RootConversionAndFkMatchTheZUpFormula) {
  TempDir dir;
  const AmassArrays s = RandomAmassArrays(6, 156, 1);
  const std::string path = dir / "walk_poses.npz";
  WriteNpz(path, AmassArchive(s), true);
  const AmassSequence seq = LoadAmass(path);
  EXPECT_EQ(seq.motion.fps, 120.0);
  EXPECT_EQ(seq.source_fps, 120.0);
  EXPECT_EQ(seq.gender, "male");
  EXPECT_EQ(seq.betas, s.betas);
  EXPECT_EQ(seq.motion.skeleton.names, Smpl22().names);
  CheckAgainstFormula(seq, s, Smpl22(), 1);
  // A pelvis up 1 m in Z-up (trans z = 1) is up 1 m in Y-up.
  EXPECT_LT((AmassZUpToYUp() * Vec3(0, 0, 1) - Vec3(0, 1, 0)).norm(), 1e-15);
  EXPECT_LT((AmassZUpToYUp() * Vec3(0, 1, 0) - Vec3(0, 0, -1)).norm(), 1e-15);
}

TEST(Amass, GenderAsBytesAndIntegerFramerate) {
  TempDir dir;
  const AmassArrays s = RandomAmassArrays(3, 156, 2);
  NpzArchive npz = AmassArchive(s);
  npz["gender"] = NpyArray::FromBytes("female");
  npz["mocap_framerate"] = NpyArray::FromInt64({}, {60});
  WriteNpz(dir / "a.npz", npz);
  const AmassSequence seq = LoadAmass(dir / "a.npz");
  EXPECT_EQ(seq.gender, "female");
  EXPECT_EQ(seq.motion.fps, 60.0);
  CheckAgainstFormula(seq, s, Smpl22(), 1);
}

TEST(Amass, BodyOnlyPosesAndFrameSteps) {
  TempDir dir;
  for (std::size_t width : {66, 72}) {
    const AmassArrays s = RandomAmassArrays(5, width, 3);
    WriteNpz(dir / "a.npz", AmassArchive(s));
    CheckAgainstFormula(LoadAmass(dir / "a.npz"), s, Smpl22(), 1);
    AmassOptions every_second;
    every_second.frame_step = 2;
    const AmassSequence half = LoadAmass(dir / "a.npz", every_second);
    EXPECT_EQ(half.motion.fps, 60.0);
    EXPECT_EQ(half.source_fps, 120.0);
    CheckAgainstFormula(half, s, Smpl22(), 2);
    AmassOptions target;
    target.target_fps = 60;
    EXPECT_EQ(LoadAmass(dir / "a.npz", target).motion.num_frames, 3u);
    target.target_fps = 30;
    EXPECT_EQ(LoadAmass(dir / "a.npz", target).motion.fps, 30.0);
  }
  // N x 52 x 3 as some converters write.
  const AmassArrays s = RandomAmassArrays(2, 156, 4);
  NpzArchive npz = AmassArchive(s);
  npz["poses"] = NpyArray::FromDoubles({2, 52, 3}, s.poses);
  WriteNpz(dir / "b.npz", npz);
  CheckAgainstFormula(LoadAmass(dir / "b.npz"), s, Smpl22(), 1);
  AmassOptions bad;
  bad.frame_step = 0;
  EXPECT_THROW(LoadAmass(dir / "b.npz", bad), Error);
}

std::string ErrorOf(const std::string& path, const AmassOptions& options = {}) {
  try {
    LoadAmass(path, options);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Amass, ShapeFilesAndFilesWithoutPosesAreNotMotions) {
  TempDir dir;
  NpzArchive shape;
  shape["betas"] = NpyArray::FromDoubles({16}, std::vector<double>(16, 0.1));
  shape["gender"] = NpyArray::FromUnicode("female");
  WriteNpz(dir / "shape.npz", shape);
  WriteNpz(dir / "other.npz", shape);
  WriteNpz(dir / "walk.npz", AmassArchive(RandomAmassArrays(2, 156, 5)));
  EXPECT_NE(ErrorOf(dir / "shape.npz").find("shape.npz: not a motion"), std::string::npos);
  const std::string msg = ErrorOf(dir / "other.npz");
  EXPECT_NE(msg.find("other.npz: not a motion: no 'poses'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("betas"), std::string::npos) << msg;  // lists what the file holds
  EXPECT_TRUE(IsAmassMotionFile(dir / "walk.npz"));
  EXPECT_FALSE(IsAmassMotionFile(dir / "shape.npz"));
  EXPECT_FALSE(IsAmassMotionFile(dir / "other.npz"));
  EXPECT_FALSE(IsAmassMotionFile(dir / "missing.npz"));
  fs::copy_file(dir / "walk.npz", dir / "walk.bin");
  EXPECT_FALSE(IsAmassMotionFile(dir / "walk.bin"));
  // Even a shape.npz with poses is rejected by name.
  fs::copy_file(dir / "walk.npz", dir / "shape.npz", fs::copy_options::overwrite_existing);
  EXPECT_FALSE(IsAmassMotionFile(dir / "shape.npz"));
  EXPECT_THROW(LoadAmass(dir / "shape.npz"), Error);
}

TEST(Amass, MalformedArraysNameTheMember) {
  TempDir dir;
  const AmassArrays s = RandomAmassArrays(3, 156, 6);
  const std::string path = dir / "m.npz";
  struct Case {
    std::function<void(NpzArchive&)> edit;
    std::string expect;
  };
  const std::vector<Case> cases = {
      {[&](NpzArchive& n) {
         n["trans"] = NpyArray::FromDoubles({2, 3}, std::vector<double>(6));
       },
       "m.npz:trans: expected shape (3, 3)"},
      {[&](NpzArchive& n) {
         n["poses"] = NpyArray::FromDoubles({3, 65}, std::vector<double>(195));
       },
       "m.npz:poses: expected N x 156"},
      {[&](NpzArchive& n) { n["poses"] = NpyArray::FromDoubles({468}, s.poses); },
       "m.npz:poses: expected N x 156"},
      {[&](NpzArchive& n) {
         std::vector<double> p = s.poses;
         p[156 + 40] = std::nan("");
         n["poses"] = NpyArray::FromDoubles({3, 156}, p);
       },
       "m.npz:poses: frame 1 has a non-finite value"},
      {[&](NpzArchive& n) { n.erase("mocap_framerate"); }, "m.npz: no 'mocap_framerate'"},
      {[&](NpzArchive& n) { n.erase("trans"); }, "no 'trans'"},
      {[&](NpzArchive& n) { n["mocap_framerate"] = NpyArray::FromDoubles({}, {-1}); },
       "frame rate must be positive"},
      {[&](NpzArchive& n) { n["mocap_framerate"] = NpyArray::FromUnicode("fast"); },
       "m.npz:mocap_framerate: expected numbers"},
      {[&](NpzArchive& n) { n["gender"] = NpyArray::FromDoubles({}, {1}); },
       "m.npz:gender: expected strings"},
  };
  for (const Case& c : cases) {
    NpzArchive npz = AmassArchive(s);
    c.edit(npz);
    WriteNpz(path, npz);
    const std::string msg = ErrorOf(path);
    EXPECT_NE(msg.find(c.expect), std::string::npos) << "expected '" << c.expect << "' in " << msg;
  }
  EXPECT_NE(ErrorOf(dir / "missing.npz").find("missing.npz"), std::string::npos);
}

TEST(Amass, ReadsAPythonWrittenSequence) {
  // fuzz/seeds/npy/amass_like.npz: written by Python's zipfile as np.savez does; poses[f, i] =
  // 0.01 (156 f + i), trans = [[0.1, 0.2, 0.9], [0.11, 0.21, 0.91]], gender b"female", 120 Hz.
  const TempDir dir("ap_amass_seed");
  const AmassSequence seq = LoadAmass(test::DecodedSeed("amass_like.npz", dir));
  EXPECT_EQ(seq.gender, "female");
  EXPECT_EQ(seq.motion.num_frames, 2u);
  EXPECT_EQ(seq.betas.size(), 16u);
  const Mat3 C = ZUpToYUp();
  EXPECT_LT(MaxDiff(seq.motion.rotations[kJoints], C * Rodrigues(1.56, 1.57, 1.58)), 1e-12);
  EXPECT_LT((seq.motion.translations[kJoints] - C * (Vec3(0.11, 0.21, 0.91) + Smpl22().offsets[0]))
                .norm(),
            1e-12);
}

// ---- SMPL model ----

struct FakeModel {
  std::size_t V = 30, J = 24, K = 10;
  std::vector<double> v_template, shapedirs, j_regressor;
  std::vector<std::int64_t> kintree;
};

FakeModel MakeFakeModel(unsigned seed, std::int64_t root_parent = -1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0), w(0.0, 1.0);
  FakeModel m;
  for (std::size_t i = 0; i < m.V * 3; ++i) m.v_template.push_back(u(rng));
  for (std::size_t i = 0; i < m.V * 3 * m.K; ++i) m.shapedirs.push_back(0.05 * u(rng));
  for (std::size_t j = 0; j < m.J; ++j) {
    std::vector<double> row(m.V);
    double sum = 0;
    for (double& x : row) sum += (x = w(rng));
    for (double x : row) m.j_regressor.push_back(x / sum);
  }
  std::vector<std::int64_t> parents(Smpl22().parents.begin(), Smpl22().parents.end());
  parents[0] = root_parent;
  parents.push_back(20);  // SMPL's left_hand
  parents.push_back(21);  // right_hand
  m.kintree = parents;
  for (std::size_t j = 0; j < m.J; ++j) m.kintree.push_back(static_cast<std::int64_t>(j));
  return m;
}

NpzArchive ModelArchive(const FakeModel& m) {
  NpzArchive npz;
  npz["v_template"] = NpyArray::FromDoubles({m.V, 3}, m.v_template);
  npz["shapedirs"] = NpyArray::FromDoubles({m.V, 3, m.K}, m.shapedirs);
  npz["J_regressor"] = NpyArray::FromDoubles({m.J, m.V}, m.j_regressor);
  npz["kintree_table"] = NpyArray::FromInt64({2, m.J}, m.kintree);
  npz["posedirs"] = NpyArray::FromDoubles({m.V, 3, 4}, std::vector<double>(m.V * 12, 0.0));
  return npz;
}

// J = J_regressor (v_template + shapedirs betas), written out with loops.
std::vector<Vec3> DirectJoints(const FakeModel& m, const std::vector<double>& betas) {
  std::vector<double> verts(m.V * 3);
  for (std::size_t v = 0; v < m.V; ++v)
    for (std::size_t c = 0; c < 3; ++c) {
      double x = m.v_template[v * 3 + c];
      for (std::size_t k = 0; k < m.K && k < betas.size(); ++k)
        x += m.shapedirs[(v * 3 + c) * m.K + k] * betas[k];
      verts[v * 3 + c] = x;
    }
  std::vector<Vec3> J(kJoints);
  for (std::size_t j = 0; j < kJoints; ++j)
    for (std::size_t c = 0; c < 3; ++c) {
      double x = 0;
      for (std::size_t v = 0; v < m.V; ++v) x += m.j_regressor[j * m.V + v] * verts[v * 3 + c];
      J[j][static_cast<Eigen::Index>(c)] = x;
    }
  return J;
}

TEST(SmplModel, JointsMatchTheDirectComputation) {
  TempDir dir;
  for (std::int64_t root_parent : {std::int64_t(-1), std::int64_t(4294967295)}) {
    const FakeModel fm = MakeFakeModel(7, root_parent);
    WriteNpz(dir / "model.npz", ModelArchive(fm));
    std::vector<double> betas(16);
    std::mt19937 rng(8);
    std::uniform_real_distribution<double> u(-2.0, 2.0);
    for (double& b : betas) b = u(rng);
    const SmplModel model = LoadSmplModel(dir / "model.npz");
    EXPECT_EQ(model.num_betas(), 10);
    EXPECT_EQ(model.parents[0], -1);
    EXPECT_EQ(model.parents[23], 21);
    for (const std::vector<double>& b : {betas, std::vector<double>{}, std::vector<double>{0.5}}) {
      const Skeleton skel = LoadSmplSkeleton(dir / "model.npz", b);
      EXPECT_EQ(skel.names, Smpl22().names);
      EXPECT_EQ(skel.parents, Smpl22().parents);
      EXPECT_EQ(skel.Validate(), "");
      const std::vector<Vec3> got = skel.RestPositions(), want = DirectJoints(fm, b);
      for (int j = 0; j < kJoints; ++j) EXPECT_LT((got[j] - want[j]).norm(), 1e-12) << j;
    }
  }
}

TEST(SmplModel, SkeletonFromTheModelDrivesAmass) {
  TempDir dir;
  const FakeModel fm = MakeFakeModel(9);
  WriteNpz(dir / "model.npz", ModelArchive(fm));
  AmassOptions options;
  options.skeleton = LoadSmplSkeleton(dir / "model.npz", {0.3, -0.2});
  const AmassArrays s = RandomAmassArrays(4, 156, 10);
  WriteNpz(dir / "walk.npz", AmassArchive(s));
  const AmassSequence seq = LoadAmass(dir / "walk.npz", options);
  EXPECT_LT((seq.motion.skeleton.offsets[0] - DirectJoints(fm, {0.3, -0.2})[0]).norm(), 1e-12);
  CheckAgainstFormula(seq, s, options.skeleton, 1);

  AmassOptions wrong;
  wrong.skeleton = Smpl22();
  wrong.skeleton.parents[15] = 9;
  EXPECT_THROW(LoadAmass(dir / "walk.npz", wrong), Error);
}

std::string ModelError(const NpzArchive& npz, const TempDir& dir) {
  WriteNpz(dir / "model.npz", npz);
  try {
    LoadSmplModel(dir / "model.npz");
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(SmplModel, BadModelsAreRejected) {
  TempDir dir;
  const FakeModel fm = MakeFakeModel(11);
  {
    FakeModel bad = fm;
    bad.kintree[15] = 9;  // head under spine3
    const std::string msg = ModelError(ModelArchive(bad), dir);
    EXPECT_NE(msg.find("model.npz:kintree_table: joint 15 ('head') has parent 9"),
              std::string::npos)
        << msg;
  }
  {
    NpzArchive npz = ModelArchive(fm);
    npz.erase("shapedirs");
    EXPECT_NE(ModelError(npz, dir).find("no 'shapedirs'"), std::string::npos);
  }
  {
    NpzArchive npz = ModelArchive(fm);
    npz["J_regressor"] = NpyArray::FromDoubles({21, fm.V}, std::vector<double>(21 * fm.V, 0.0));
    EXPECT_NE(ModelError(npz, dir).find("model.npz:J_regressor: expected a dense J x 30"),
              std::string::npos);
  }
  {
    NpzArchive npz = ModelArchive(fm);
    npz["v_template"] = NpyArray::FromDoubles({fm.V * 3}, fm.v_template);
    EXPECT_NE(ModelError(npz, dir).find("model.npz:v_template"), std::string::npos);
  }
  {
    FakeModel bad = fm;
    bad.kintree[24 + 3] = 99;  // a joint id out of range
    EXPECT_NE(ModelError(ModelArchive(bad), dir).find("kintree_table"), std::string::npos);
  }
}

}  // namespace
}  // namespace ap
