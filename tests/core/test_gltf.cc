// glTF binary export: the written .glb is parsed back here (header, JSON chunk with
// nlohmann-json, BIN chunk) and checked against the motion: node tree and names, rest
// translations, accessor counts and min/max, 4-byte alignment, the root translation and joint
// rotations at given frames; a ground-truth skeleton with "gt_" names; quaternion hemisphere
// continuity; malformed motions and unwritable paths throw ap::Error and leave an old file intact.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/gltf.h"
#include "core/motion.h"
#include "core/skeleton.h"

namespace ap {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

using test::RandomSmplMotion;
using test::TempDir;

std::string ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

std::uint32_t U32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b[at + i]);
  return v;
}

// A parsed .glb: the JSON document and the BIN chunk.
struct Glb {
  json doc;
  std::string bin;

  // The float values of accessor `index`, checked against its bufferView.
  std::vector<float> Floats(int index) const {
    const json& acc = doc["accessors"][index];
    EXPECT_EQ(acc["componentType"].get<int>(), 5126);
    const json& view = doc["bufferViews"][acc["bufferView"].get<int>()];
    const std::size_t offset = view.value("byteOffset", 0) + acc.value("byteOffset", 0);
    const std::string type = acc["type"];
    const std::size_t comps = type == "SCALAR" ? 1 : type == "VEC3" ? 3 : type == "VEC4" ? 4 : 0;
    const std::size_t n = acc["count"].get<std::size_t>() * comps;
    EXPECT_LE(offset + n * 4, bin.size());
    EXPECT_LE(acc.value("byteOffset", 0) + n * 4, view["byteLength"].get<std::size_t>());
    std::vector<float> out(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t u = U32(bin, offset + 4 * i);
      std::memcpy(&out[i], &u, 4);
    }
    return out;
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
  WriteGlb(path, m);
  const Glb g = ParseGlb(ReadFile(path));
  const json& doc = g.doc;
  EXPECT_EQ(doc["asset"]["version"], "2.0");
  ASSERT_EQ(doc["nodes"].size(), 22u);
  EXPECT_EQ(doc["scenes"][doc["scene"].get<int>()]["nodes"], json::array({0}));
  // Names, parents (from children lists) and rest translations.
  std::vector<int> parent(22, -1);
  for (int j = 0; j < 22; ++j) {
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
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(t[f * 3 + k], m.translations[f * 22][k], 1e-6);
  EXPECT_EQ(ChannelOutput(anim, 5, "translation"), -1);  // offsets only: not animated
  for (int j : {0, 5, 18, 21}) {
    const std::vector<float> q = g.Floats(ChannelOutput(anim, j, "rotation"));
    ASSERT_EQ(q.size(), 25u * 4);
    const Quat got(q[f * 4 + 3], q[f * 4 + 0], q[f * 4 + 1], q[f * 4 + 2]);  // stored x y z w
    EXPECT_NEAR(got.norm(), 1.0, 1e-6);
    const Mat3 R = got.normalized().toRotationMatrix();
    EXPECT_LT((R - m.rotations[f * 22 + j]).cwiseAbs().maxCoeff(), 2e-6) << "joint " << j;
  }
}

TEST(Gltf, GroundTruthSkeletonRidesAlong) {
  const Motion pred = RandomSmplMotion(10, 60.0, 1);
  const Motion gt = RandomSmplMotion(12, 30.0, 2);
  GlbOptions o;
  o.second = &gt;
  o.second_offset = Vec3(1, 0, 0);
  const Glb g = ParseGlb(FormatGlb(pred, o));
  ASSERT_EQ(g.doc["nodes"].size(), 44u);
  EXPECT_EQ(g.doc["scenes"][0]["nodes"], json::array({0, 22}));
  EXPECT_EQ(g.doc["nodes"][22]["name"], "gt_pelvis");
  EXPECT_EQ(g.doc["nodes"][22 + 21]["name"], "gt_right_wrist");
  EXPECT_EQ(g.doc["nodes"][22]["children"], json::array({23, 24, 25}));
  const json& anim = g.doc["animations"][0];
  EXPECT_EQ(anim["channels"].size(), 46u);
  const int out = ChannelOutput(anim, 22, "translation");
  ASSERT_GE(out, 0);
  const std::vector<float> t = g.Floats(out);
  ASSERT_EQ(t.size(), 12u * 3);
  EXPECT_NEAR(t[3 * 4 + 0], gt.translations[4 * 22].x() + 1.0, 1e-6);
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
    m.rotations[f * 22 + 3] = AxisRotation(1, Deg2Rad(20.0 * static_cast<double>(f)));
    m.translations[f * 22 + 12] = m.skeleton.offsets[12] * (1.0 + 0.01 * static_cast<double>(f));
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
  EXPECT_NEAR(t[3 * 20 + 1], m.translations[20 * 22 + 12].y(), 1e-6);
}

TEST(Gltf, OneFrameMotionIsValid) {
  const Motion m = RandomSmplMotion(1, 60.0, 4);
  const Glb g = ParseGlb(FormatGlb(m));
  const json& in = g.doc["accessors"][g.doc["animations"][0]["samplers"][0]["input"].get<int>()];
  EXPECT_EQ(in["count"], 1);
  EXPECT_EQ(in["min"][0].get<double>(), 0.0);
  EXPECT_EQ(in["max"][0].get<double>(), 0.0);
}

TEST(Gltf, MalformedMotionsThrowAndLeaveTheOldFile) {
  TempDir dir;
  const std::string path = dir / "keep.glb";
  WriteText(path, "old contents");
  Motion m = RandomSmplMotion(5, 30.0, 5);
  Motion bad = m;
  bad.rotations[2 * 22 + 7](1, 1) = std::nan("");
  EXPECT_THROW(WriteGlb(path, bad), Error);
  bad = m;
  bad.num_frames = 0;
  bad.rotations.clear();
  bad.translations.clear();
  EXPECT_THROW(WriteGlb(path, bad), Error);
  bad = m;
  bad.rotations.pop_back();
  EXPECT_THROW(WriteGlb(path, bad), Error);
  bad = m;
  bad.fps = 0;
  EXPECT_THROW(WriteGlb(path, bad), Error);
  bad = m;
  bad.skeleton.parents[3] = 5;
  EXPECT_THROW(WriteGlb(path, bad), Error);
  GlbOptions clash;
  clash.second = &m;
  clash.second_prefix = "";
  EXPECT_THROW(WriteGlb(path, m, clash), Error);
  EXPECT_EQ(ReadFile(path), "old contents");
  try {
    WriteGlb(path, bad);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  // Unwritable: a missing folder, a path that is a folder.
  EXPECT_THROW(WriteGlb(dir / "no/such/dir/m.glb", m), Error);
  fs::create_directories(dir / "adir");
  EXPECT_THROW(WriteGlb(dir / "adir", m), Error);
  EXPECT_TRUE(fs::is_directory(dir / "adir"));
  // No temporary files left behind.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir / "")) files += e.is_regular_file() ? 1 : 0;
  EXPECT_EQ(files, 1);
}

}  // namespace
}  // namespace ap
