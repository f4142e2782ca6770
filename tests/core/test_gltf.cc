// glTF export: the written .glb (header, JSON chunk with nlohmann-json, BIN chunk) and .gltf
// (JSON, data: URI) are parsed back here and checked against the motion: node tree and names,
// rest translations, accessor counts and min/max, 4-byte alignment, the root translation and
// joint rotations at given frames; the skinned armature (skin joints, inverse bind matrices, the
// body's prisms, weights, normals); a ground-truth skeleton with "gt_" names; quaternion
// hemisphere continuity; the frame rate in extras; .gltf = .glb's document; malformed motions,
// unknown extensions and unwritable paths throw ap::Error and leave an old file intact. The
// Khronos validator (tools/gltf-validate) must find no error and no warning in real takes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>

#include "../motion_fixtures.h"
#include "../run_command.h"
#include "core/error.h"
#include "core/motion.h"
#include "core/skeleton.h"
#include "io/export.h"
#include "io/gltf.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

namespace fs = std::filesystem;
using nlohmann::json;

using test::DecodeBase64;
using test::RandomSmplMotion;
using test::TempDir;

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

std::uint32_t U32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b[at + i]);
  return v;
}

// A parsed .glb or .gltf: the JSON document and the buffer.
struct Glb {
  json doc;
  std::string bin;

  // The float values of accessor `index`, checked against its bufferView.
  std::vector<float> Floats(int index) const {
    const auto [offset, n] = Elements(index, 5126, 4);
    std::vector<float> out(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t u = U32(bin, offset + 4 * i);
      std::memcpy(&out[i], &u, 4);
    }
    return out;
  }

  // The unsigned-short values of accessor `index` (JOINTS_0).
  std::vector<int> Ushorts(int index) const {
    const auto [offset, n] = Elements(index, 5123, 2);
    std::vector<int> out(n);
    for (std::size_t i = 0; i < n; ++i)
      out[i] = static_cast<unsigned char>(bin[offset + 2 * i]) |
               static_cast<unsigned char>(bin[offset + 2 * i + 1]) << 8;
    return out;
  }

 private:
  // Where accessor `index`'s values start in `bin` and how many there are; checks its component
  // type, its bounds and its alignment.
  std::pair<std::size_t, std::size_t> Elements(int index, int component, std::size_t size) const {
    const json& acc = doc["accessors"][index];
    EXPECT_EQ(acc["componentType"].get<int>(), component);
    const json& view = doc["bufferViews"][acc["bufferView"].get<int>()];
    const std::size_t offset = view.value("byteOffset", 0) + acc.value("byteOffset", 0);
    const std::string type = acc["type"];
    const std::size_t comps = type == "SCALAR" ? 1
                              : type == "VEC3" ? 3
                              : type == "VEC4" ? 4
                              : type == "MAT4" ? 16
                                               : 0;
    const std::size_t n = acc["count"].get<std::size_t>() * comps;
    EXPECT_EQ(offset % 4, 0u);
    EXPECT_LE(offset + n * size, bin.size());
    EXPECT_LE(acc.value("byteOffset", 0) + n * size, view["byteLength"].get<std::size_t>());
    return {offset, n};
  }
};

Glb ParseGlb(const std::string& bytes) {
  Glb g;
  EXPECT_GE(bytes.size(), 28u);
  EXPECT_EQ(U32(bytes, 0), 0x46546C67u);  // "glTF"
  EXPECT_EQ(U32(bytes, 4), 2u);
  EXPECT_EQ(U32(bytes, 8), bytes.size());
  const std::uint32_t json_len = U32(bytes, 12);
  EXPECT_EQ(U32(bytes, 16), 0x4E4F534Au);  // JSON
  EXPECT_EQ(json_len % 4, 0u);
  g.doc = json::parse(bytes.substr(20, json_len));
  const std::size_t bin_at = 20 + json_len;
  const std::uint32_t bin_len = U32(bytes, bin_at);
  EXPECT_EQ(U32(bytes, bin_at + 4), 0x004E4942u);  // BIN
  EXPECT_EQ(bin_len % 4, 0u);
  EXPECT_EQ(bin_at + 8 + bin_len, bytes.size());
  g.bin = bytes.substr(bin_at + 8, bin_len);
  EXPECT_LE(g.doc["buffers"][0]["byteLength"].get<std::size_t>(), g.bin.size());
  return g;
}

Glb ParseGltf(const std::string& text) {
  Glb g;
  g.doc = json::parse(text);
  const std::string uri = g.doc["buffers"][0]["uri"];
  const std::string prefix = "data:application/octet-stream;base64,";
  EXPECT_EQ(uri.substr(0, prefix.size()), prefix);
  g.bin = DecodeBase64(uri.substr(prefix.size()));
  EXPECT_EQ(g.doc["buffers"][0]["byteLength"].get<std::size_t>(), g.bin.size());
  return g;
}

Vec3 At(const std::vector<float>& v, std::size_t i) {
  return Vec3(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
}

// The sampler output accessor of the channel targeting (node, path), or -1.
int ChannelOutput(const json& anim, int node, const std::string& path) {
  for (const json& c : anim["channels"])
    if (c["target"]["node"] == node && c["target"]["path"] == path)
      return anim["samplers"][c["sampler"].get<int>()]["output"].get<int>();
  return -1;
}

TEST(Gltf, NodeTreeAccessorsAndValuesMatchTheMotion) {
  TempDir dir;
  const Motion m = RandomSmplMotion(25, 30.0, 7);
  const std::string path = dir / "m.glb";
  WriteGltf(path, m);
  const Glb g = ParseGlb(ap::test::Slurp(path));
  const json& doc = g.doc;
  EXPECT_EQ(doc["asset"]["version"], "2.0");
  ASSERT_EQ(doc["nodes"].size(), 24u);  // 22 joints, the armature, the body
  EXPECT_EQ(doc["scenes"][doc["scene"].get<int>()]["nodes"], json::array({22, 23}));
  // Names, parents (from children lists) and rest translations.
  std::vector<int> parent(J, -1);
  for (int j = 0; j < J; ++j) {
    const json& n = doc["nodes"][j];
    EXPECT_EQ(n["name"], Smpl22().names[j]);
    EXPECT_FALSE(n.contains("matrix"));
    for (int c : n.value("children", std::vector<int>{})) parent[c] = j;
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(n["translation"][k].get<double>(), Smpl22().offsets[j][k], 1e-7);
  }
  EXPECT_EQ(parent, Smpl22().parents);
  EXPECT_EQ(doc["nodes"][1]["name"], "left_hip");
  EXPECT_NEAR(doc["nodes"][1]["translation"][0].get<double>(), 0.069520, 1e-6);  // smpl22.md

  // Every bufferView 4-byte aligned, inside the buffer.
  for (const json& v : doc["bufferViews"]) {
    EXPECT_EQ(v.value("byteOffset", 0) % 4, 0u);
    EXPECT_LE(v.value("byteOffset", 0) + v["byteLength"].get<std::size_t>(),
              doc["buffers"][0]["byteLength"].get<std::size_t>());
  }

  ASSERT_EQ(doc["animations"].size(), 1u);
  const json& anim = doc["animations"][0];
  EXPECT_EQ(anim["channels"].size(), 23u);  // 22 rotations + the root's translation
  for (const json& s : anim["samplers"]) {
    EXPECT_EQ(s["interpolation"], "LINEAR");
    const json& in = doc["accessors"][s["input"].get<int>()];
    EXPECT_EQ(in["count"], 25);
    EXPECT_EQ(in["type"], "SCALAR");
    EXPECT_FLOAT_EQ(in["min"][0].get<float>(), 0.0f);
    EXPECT_FLOAT_EQ(in["max"][0].get<float>(), static_cast<float>(24 / 30.0));
    EXPECT_EQ(doc["accessors"][s["output"].get<int>()]["count"], 25);
  }
  const std::vector<float> times = g.Floats(anim["samplers"][0]["input"].get<int>());
  EXPECT_FLOAT_EQ(times[10], static_cast<float>(10 / 30.0));

  // Root translation and rotations at frame 13 equal the motion's.
  const std::size_t f = 13;
  const std::vector<float> t = g.Floats(ChannelOutput(anim, 0, "translation"));
  ASSERT_EQ(t.size(), 25u * 3);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(t[f * 3 + k], m.translations[f * J][k], 1e-6);
  EXPECT_EQ(ChannelOutput(anim, 5, "translation"), -1);  // offsets only: not animated
  for (int j : {0, 5, 18, 21}) {
    const std::vector<float> q = g.Floats(ChannelOutput(anim, j, "rotation"));
    ASSERT_EQ(q.size(), 25u * 4);
    const Quat got(q[f * 4 + 3], q[f * 4 + 0], q[f * 4 + 1], q[f * 4 + 2]);  // stored x y z w
    EXPECT_NEAR(got.norm(), 1.0, 1e-6);
    const Mat3 R = got.normalized().toRotationMatrix();
    EXPECT_LT((R - m.rotations[f * J + j]).cwiseAbs().maxCoeff(), 2e-6) << "joint " << j;
  }
}

TEST(Gltf, GroundTruthSkeletonRidesAlong) {
  const Motion pred = RandomSmplMotion(10, 60.0, 1);
  const Motion gt = RandomSmplMotion(12, 30.0, 2);
  GltfOptions o;
  o.second = &gt;
  o.second_offset = Vec3(1, 0, 0);
  const Glb g = ParseGlb(FormatGlb(pred, o));
  ASSERT_EQ(g.doc["nodes"].size(), 48u);
  EXPECT_EQ(g.doc["scenes"][0]["nodes"], json::array({44, 45, 46, 47}));
  EXPECT_EQ(g.doc["nodes"][22]["name"], "gt_pelvis");
  EXPECT_EQ(g.doc["nodes"][22 + 21]["name"], "gt_right_wrist");
  EXPECT_EQ(g.doc["nodes"][22]["children"], json::array({23, 24, 25}));
  // Its own armature, skin and body.
  EXPECT_EQ(g.doc["nodes"][46]["name"], "gt_skeleton");
  EXPECT_EQ(g.doc["nodes"][46]["children"], json::array({22}));
  EXPECT_EQ(g.doc["nodes"][47]["name"], "gt_body");
  EXPECT_EQ(g.doc["nodes"][47]["skin"], 1);
  EXPECT_EQ(g.doc["nodes"][47]["mesh"], 1);
  const json& skin = g.doc["skins"][1];
  EXPECT_EQ(skin["name"], "gt_skeleton");
  EXPECT_EQ(skin["skeleton"], 22);
  EXPECT_EQ(skin["joints"][0], 22);
  EXPECT_EQ(skin["joints"][21], 43);
  // The rest pose the inverse bind matrices undo includes the offset.
  const std::vector<float> ibm = g.Floats(skin["inverseBindMatrices"].get<int>());
  EXPECT_NEAR(ibm[12], -(gt.skeleton.offsets[0].x() + 1.0), 1e-6);
  auto body_min_x = [&](int mesh) {
    const int pos = g.doc["meshes"][mesh]["primitives"][0]["attributes"]["POSITION"];
    return g.doc["accessors"][pos]["min"][0].get<double>();
  };
  EXPECT_NEAR(body_min_x(1) - body_min_x(0), 1.0, 1e-6);  // the same skeleton, 1 m on
  const json& anim = g.doc["animations"][0];
  EXPECT_EQ(anim["channels"].size(), 46u);
  const int out = ChannelOutput(anim, 22, "translation");
  ASSERT_GE(out, 0);
  const std::vector<float> t = g.Floats(out);
  ASSERT_EQ(t.size(), 12u * 3);
  EXPECT_NEAR(t[3 * 4 + 0], gt.translations[4 * J].x() + 1.0, 1e-6);
  // The ground truth has its own time line (12 keys at 30 Hz).
  for (const json& c : anim["channels"])
    if (c["target"]["node"].get<int>() >= 22) {
      const json& in =
          g.doc["accessors"][anim["samplers"][c["sampler"].get<int>()]["input"].get<int>()];
      EXPECT_EQ(in["count"], 12);
      EXPECT_FLOAT_EQ(in["max"][0].get<float>(), static_cast<float>(11 / 30.0));
    }
}

TEST(Gltf, QuaternionsStayOnOneHemisphereAndAnimatedOffsetsGetChannels) {
  Motion m = RandomSmplMotion(40, 30.0, 3);
  // Joint 3 spins about Y, 20 degrees a frame: q and -q alternate without the hemisphere fix.
  for (std::size_t f = 0; f < m.num_frames; ++f) {
    m.rotations[f * J + 3] = AxisRotation(1, Deg2Rad(20.0 * static_cast<double>(f)));
    m.translations[f * J + 12] = m.skeleton.offsets[12] * (1.0 + 0.01 * static_cast<double>(f));
  }
  const Glb g = ParseGlb(FormatGlb(m));
  const json& anim = g.doc["animations"][0];
  const std::vector<float> q = g.Floats(ChannelOutput(anim, 3, "rotation"));
  for (std::size_t f = 1; f < m.num_frames; ++f) {
    double dot = 0;
    for (int k = 0; k < 4; ++k) dot += q[4 * f + k] * q[4 * (f - 1) + k];
    EXPECT_GT(dot, 0.9) << "frame " << f;  // cos(10 deg) = 0.985
  }
  const int neck = ChannelOutput(anim, 12, "translation");
  ASSERT_GE(neck, 0);
  const std::vector<float> t = g.Floats(neck);
  EXPECT_NEAR(t[3 * 20 + 1], m.translations[20 * J + 12].y(), 1e-6);
}

TEST(Gltf, OneFrameMotionIsValid) {
  const Motion m = RandomSmplMotion(1, 60.0, 4);
  const Glb g = ParseGlb(FormatGlb(m));
  const json& in = g.doc["accessors"][g.doc["animations"][0]["samplers"][0]["input"].get<int>()];
  EXPECT_EQ(in["count"], 1);
  EXPECT_EQ(in["min"][0].get<double>(), 0.0);
  EXPECT_EQ(in["max"][0].get<double>(), 0.0);
}

// The armature: a node over the root joint, a skin of the 22 joints whose inverse bind matrices
// undo the rest pose, and a body node at the scene root with a closed prism per bone.
TEST(Gltf, SkinnedArmatureWithABodyPerBone) {
  const Motion m = RandomSmplMotion(5, 30.0, 8);
  const Glb g = ParseGlb(FormatGlb(m));
  const json& doc = g.doc;
  const json& arma = doc["nodes"][22];
  EXPECT_EQ(arma["name"], "skeleton");
  EXPECT_EQ(arma["children"], json::array({0}));
  EXPECT_FALSE(arma.contains("translation"));
  const json& body = doc["nodes"][23];
  EXPECT_EQ(body["name"], "body");
  EXPECT_EQ(body["skin"], 0);
  EXPECT_EQ(body["mesh"], 0);
  EXPECT_FALSE(body.contains("translation"));  // a skinned mesh's own transform is ignored
  for (const json& n : doc["nodes"])           // the body is nobody's child
    for (int c : n.value("children", std::vector<int>{})) EXPECT_NE(c, 23);

  ASSERT_EQ(doc["skins"].size(), 1u);
  const json& skin = doc["skins"][0];
  EXPECT_EQ(skin["name"], "skeleton");
  EXPECT_EQ(skin["skeleton"], 0);
  std::vector<int> all(J);
  for (int j = 0; j < J; ++j) all[j] = j;
  EXPECT_EQ(skin["joints"], all);
  const int ibm_acc = skin["inverseBindMatrices"];
  EXPECT_EQ(doc["accessors"][ibm_acc]["type"], "MAT4");
  const std::vector<float> ibm = g.Floats(ibm_acc);
  ASSERT_EQ(ibm.size(), 22u * 16);
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  for (int j = 0; j < J; ++j)
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {  // column-major: element (r, c) at 4 c + r
        const double want = r == c ? 1.0 : c == 3 && r < 3 ? -rest[j][r] : 0.0;
        EXPECT_NEAR(ibm[16 * j + 4 * c + r], want, 1e-6) << "joint " << j;
      }

  const json& prim = doc["meshes"][0]["primitives"][0];
  EXPECT_FALSE(prim.contains("indices"));
  const json& at = prim["attributes"];
  const std::vector<float> pos = g.Floats(at["POSITION"]), nrm = g.Floats(at["NORMAL"]);
  const std::vector<float> weights = g.Floats(at["WEIGHTS_0"]);
  const std::vector<int> joints = g.Ushorts(at["JOINTS_0"]);
  const std::size_t V = pos.size() / 3;
  ASSERT_EQ(V, 21u * 36);  // 21 bones, 12 triangles each
  ASSERT_EQ(nrm.size(), V * 3);
  ASSERT_EQ(joints.size(), V * 4);
  ASSERT_EQ(weights.size(), V * 4);
  const json& pos_acc = doc["accessors"][at["POSITION"].get<int>()];
  for (int c = 0; c < 3; ++c) {
    float lo = INFINITY, hi = -INFINITY;
    for (std::size_t i = 0; i < V; ++i)
      lo = std::min(lo, pos[3 * i + c]), hi = std::max(hi, pos[3 * i + c]);
    EXPECT_EQ(pos_acc["min"][c].get<float>(), lo);
    EXPECT_EQ(pos_acc["max"][c].get<float>(), hi);
  }
  // Bone b (36 vertices) runs from joint p = parent(b + 1) to joint b + 1, bound to p only.
  for (std::size_t bone = 0; bone < 21; ++bone) {
    const int child = static_cast<int>(bone) + 1, p = Smpl22().parents[child];
    const Vec3 a = rest[p], axis = rest[child] - rest[p];
    Vec3 centre = Vec3::Zero();
    for (std::size_t i = 36 * bone; i < 36 * bone + 36; ++i) centre += At(pos, i) / 36.0;
    for (std::size_t i = 36 * bone; i < 36 * bone + 36; ++i) {
      EXPECT_EQ(joints[4 * i], p);
      EXPECT_EQ(weights[4 * i], 1.0f);
      for (int k = 1; k < 4; ++k) EXPECT_EQ(weights[4 * i + k], 0.0f);
      const double along = (At(pos, i) - a).dot(axis) / axis.squaredNorm();
      EXPECT_NEAR(along, 0.5, 0.5 + 1e-6) << "bone " << bone;
      EXPECT_LE((At(pos, i) - a - along * axis).norm(), 0.1 * axis.norm() + 1e-6);
    }
    // Flat unit normals, pointing out of the prism and agreeing with the winding.
    for (std::size_t t = 12 * bone; t < 12 * bone + 12; ++t) {
      const Vec3 p0 = At(pos, 3 * t), p1 = At(pos, 3 * t + 1), p2 = At(pos, 3 * t + 2);
      const Vec3 n = At(nrm, 3 * t);
      EXPECT_NEAR(n.norm(), 1.0, 1e-6);
      EXPECT_EQ(At(nrm, 3 * t + 1), n);
      EXPECT_GT((p1 - p0).cross(p2 - p0).dot(n), 0.0);
      EXPECT_GT(n.dot((p0 + p1 + p2) / 3.0 - centre), 0.0) << "triangle " << t;
    }
  }
}

// A one-joint skeleton has a skin but no bones, so no body; a bone on its parent gets no prism.
TEST(Gltf, NoPrismForZeroLengthBones) {
  Motion m = RandomSmplMotion(3, 30.0, 9);
  m.skeleton.offsets[15] = Vec3::Zero();  // the head on the neck
  for (std::size_t f = 0; f < m.num_frames; ++f) m.translations[f * J + 15] = Vec3::Zero();
  const Glb g = ParseGlb(FormatGlb(m));
  EXPECT_EQ(
      g.doc["accessors"][g.doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"].get<int>()]
           ["count"],
      20 * 36);
  Motion one;
  one.skeleton.names = {"root"};
  one.skeleton.parents = {-1};
  one.skeleton.offsets = {Vec3(0, 1, 0)};
  one.fps = 30;
  one.num_frames = 2;
  one.rotations = {Mat3::Identity(), Mat3::Identity()};
  one.translations = {Vec3(0, 1, 0), Vec3(0, 1.1, 0)};
  const Glb h = ParseGlb(FormatGlb(one));
  EXPECT_EQ(h.doc["nodes"].size(), 2u);
  EXPECT_EQ(h.doc["skins"].size(), 1u);
  EXPECT_FALSE(h.doc.contains("meshes"));
}

// .gltf holds the .glb's document with the buffer as a data: URI; WriteGltf goes by extension.
TEST(Gltf, GltfIsTheGlbDocumentWithTheBufferInline) {
  TempDir dir;
  const Motion pred = RandomSmplMotion(12, 60.0, 10), gt = RandomSmplMotion(12, 60.0, 11);
  GltfOptions o;
  o.second = &gt;
  WriteGltf(dir / "m.gltf", pred, o);
  WriteGltf(dir / "m.GLB", pred, o);
  const Glb text = ParseGltf(ap::test::Slurp(dir / "m.gltf"));
  const Glb bin = ParseGlb(ap::test::Slurp(dir / "m.GLB"));
  json a = text.doc, b = bin.doc;
  a.erase("buffers");
  b.erase("buffers");
  EXPECT_EQ(a, b);
  EXPECT_EQ(text.bin, bin.bin.substr(0, text.bin.size()));
  EXPECT_EQ(text.doc["buffers"][0]["byteLength"], bin.doc["buffers"][0]["byteLength"]);
  EXPECT_EQ(text.Floats(5), bin.Floats(5));
}

// glTF has no frame rate: it goes in extras (document and scene), whole when nearly whole, and
// the key times follow it.
TEST(Gltf, FrameRateAndFrameCountInExtras) {
  Motion m = RandomSmplMotion(30, 1.0 / 0.0083333, 12);  // a BVH's 120.00048 fps
  Glb g = ParseGlb(FormatGlb(m));
  const json want = {{"fps", 120.0}, {"frames", 30}};
  EXPECT_EQ(g.doc["extras"], want);
  EXPECT_EQ(g.doc["scenes"][0]["extras"], want);
  const std::vector<float> times = g.Floats(g.doc["animations"][0]["samplers"][0]["input"]);
  EXPECT_EQ(times[29], static_cast<float>(29 / 120.0));
  m.fps = 29.97;
  g = ParseGlb(FormatGlb(m));
  EXPECT_EQ(g.doc["extras"]["fps"], 29.97);
  EXPECT_EQ(g.Floats(g.doc["animations"][0]["samplers"][0]["input"])[29],
            static_cast<float>(29 / 29.97));
}

// The Khronos glTF validator (tools/gltf-validate/validate.js, npm gltf-validator) on a real
// take (CMU 01_01: 31 joints, 2752 frames at 120 Hz, zero-length bones) as .glb and .gltf, alone
// and with a second skeleton at 60 Hz, and on SMPL-22 with a ground truth at another rate: no
// error, no warning.
TEST(Gltf, KhronosValidatorFindsNoErrorOrWarning) {
  const std::string validator = std::string(AP_SOURCE_DIR) + "/tools/gltf-validate";
  ASSERT_TRUE(fs::exists(validator + "/node_modules/gltf-validator/package.json"))
      << "the Khronos glTF validator is not installed in " << validator
      << "/node_modules: run scripts/install-deps.sh";
  const std::string take = "/usr/share/assimp/models/BVH/01_01.bvh";
  ASSERT_TRUE(fs::exists(take)) << take << " is missing: run scripts/install-deps.sh "
                                << "(Debian package assimp-testmodels)";
  TempDir dir;
  const Motion cmu = ReadMotionFile(take);
  const Motion cmu60 = Resample(cmu, 60.0);
  const Motion pred = RandomSmplMotion(50, 60.0, 13), gt = RandomSmplMotion(40, 30.0, 14);
  GltfOptions with_cmu60, with_gt;
  with_cmu60.second = &cmu60;
  with_cmu60.second_offset = Vec3(100, 0, 0);
  with_gt.second = &gt;
  std::string files;
  for (const char* ext : {".glb", ".gltf"}) {
    const std::string a = dir / (std::string("cmu") + ext), b = dir / (std::string("cmu-2") + ext),
                      c = dir / (std::string("smpl-gt") + ext);
    WriteGltf(a, cmu);
    WriteGltf(b, cmu, with_cmu60);
    WriteGltf(c, pred, with_gt);
    files += " '" + a + "' '" + b + "' '" + c + "'";
  }
  const std::string cmd = "node '" + validator + "/validate.js'" + files + " 2>&1";
  const test::CommandResult r = test::RunCommand(cmd);
  const std::string& out = r.output;
  ASSERT_NE(r.exit_code, -1) << out;
  EXPECT_EQ(r.exit_code, 0) << cmd << "\n" << out;
  for (const char* line : {"cmu.glb: 0 errors, 0 warnings", "cmu-2.gltf: 0 errors, 0 warnings",
                           "smpl-gt.glb: 0 errors, 0 warnings"})
    EXPECT_NE(out.find(line), std::string::npos) << line << "\n" << out;
}

TEST(Gltf, MalformedMotionsThrowAndLeaveTheOldFile) {
  TempDir dir;
  const std::string path = dir / "keep.glb";
  WriteText(path, "old contents");
  Motion m = RandomSmplMotion(5, 30.0, 5);
  Motion bad = m;
  bad.rotations[2 * J + 7](1, 1) = std::nan("");
  EXPECT_THROW(WriteGltf(path, bad), Error);
  bad = m;
  bad.num_frames = 0;
  bad.rotations.clear();
  bad.translations.clear();
  EXPECT_THROW(WriteGltf(path, bad), Error);
  bad = m;
  bad.rotations.pop_back();
  EXPECT_THROW(WriteGltf(path, bad), Error);
  bad = m;
  bad.fps = 0;
  EXPECT_THROW(WriteGltf(path, bad), Error);
  bad = m;
  bad.skeleton.parents[3] = 5;
  EXPECT_THROW(WriteGltf(path, bad), Error);
  GltfOptions clash;
  clash.second = &m;
  clash.second_prefix = "";
  EXPECT_THROW(WriteGltf(path, m, clash), Error);
  EXPECT_THROW(WriteGltf(dir / "m.gltx", m), Error);
  bad = m;
  bad.skeleton.names[4] = "knee\xff";  // not UTF-8
  EXPECT_THROW(WriteGltf(path, bad), Error);
  EXPECT_THROW(FormatGltf(bad), Error);
  EXPECT_EQ(ap::test::Slurp(path), "old contents");
  try {
    WriteGltf(path, bad);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  // Unwritable: a missing folder, a path that is a folder.
  EXPECT_THROW(WriteGltf(dir / "no/such/dir/m.glb", m), Error);
  fs::create_directories(dir / "adir.glb");
  EXPECT_THROW(WriteGltf(dir / "adir.glb", m), Error);
  EXPECT_TRUE(fs::is_directory(dir / "adir.glb"));
  // No temporary files left behind.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir / "")) files += e.is_regular_file() ? 1 : 0;
  EXPECT_EQ(files, 1);
}

}  // namespace
}  // namespace ap
