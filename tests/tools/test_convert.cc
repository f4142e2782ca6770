// `avatarposer convert` to glTF: runs the built binary (AP_BIN_DIR) on a BVH written here and
// reads the .gltf / .glb back (JSON, data: URI, the GLB header): the skinned armature, the ground
// truth's, the key times; unknown output types and --gt with BVH output are refused.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "../motion_fixtures.h"
#include "../run_command.h"
#include "core/skeleton.h"
#include "io/bvh.h"

namespace ap {
namespace {

using nlohmann::json;

// `avatarposer convert args` (stdout dropped, stderr in error).
test::CommandResult Convert(const std::string& args) {
  return test::RunCommand("'" + std::string(AP_BIN_DIR) + "/avatarposer' convert " + args +
                          " >/dev/null");
}

TEST(Convert, BvhToGltfAndGlbWithTheGroundTruth) {
  test::TempDir dir;
  const std::string pred = dir / "pred.bvh", gt = dir / "gt.bvh";
  WriteBvh(pred, test::RandomSmplMotion(20, 60.0, 1));
  WriteBvh(gt, test::RandomSmplMotion(10, 30.0, 2));
  test::CommandResult r = Convert("'" + pred + "' '" + (dir / "m.gltf") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const json doc = json::parse(ap::test::Slurp(dir / "m.gltf"));
  EXPECT_EQ(doc["asset"]["version"], "2.0");
  EXPECT_EQ(doc["nodes"].size(), 24u);  // 22 joints, the armature, the body
  EXPECT_EQ(doc["nodes"][0]["name"], "pelvis");
  EXPECT_EQ(doc["skins"][0]["joints"].size(), 22u);
  EXPECT_EQ(doc["nodes"][23]["skin"], 0);
  EXPECT_EQ(doc["buffers"][0]["uri"].get<std::string>().rfind("data:", 0), 0u);
  EXPECT_EQ(doc["scenes"][0]["extras"]["fps"], 60.0);
  EXPECT_EQ(doc["accessors"][doc["animations"][0]["samplers"][0]["input"].get<int>()]["count"], 20);

  r = Convert("'" + pred + "' '" + (dir / "m.glb") + "' --gt '" + gt + "' --gt-offset 1,0,0");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const std::string glb = ap::test::Slurp(dir / "m.glb");
  ASSERT_GE(glb.size(), 20u);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  std::uint32_t json_len = 0;
  for (int i = 3; i >= 0; --i) json_len = (json_len << 8) | static_cast<unsigned char>(glb[12 + i]);
  const json bin_doc = json::parse(glb.substr(20, json_len));
  EXPECT_EQ(bin_doc["nodes"].size(), 48u);
  EXPECT_EQ(bin_doc["nodes"][22]["name"], "gt_pelvis");
  EXPECT_EQ(bin_doc["skins"].size(), 2u);
  EXPECT_EQ(bin_doc["nodes"][47]["name"], "gt_body");
  EXPECT_NEAR(bin_doc["nodes"][22]["translation"][0].get<double>(), Smpl22().offsets[0].x() + 1.0,
              1e-6);
}

TEST(Convert, RefusesUnknownOutputsAndGroundTruthOutsideGltf) {
  test::TempDir dir;
  const std::string pred = dir / "pred.bvh";
  WriteBvh(pred, test::RandomSmplMotion(3, 30.0, 3));
  test::CommandResult r = Convert("'" + pred + "' '" + (dir / "m.fbx") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find(".bvh, .glb, .gltf, .npz"), std::string::npos) << r.error;
  r = Convert("'" + pred + "' '" + (dir / "m.bvh") + "' --gt '" + pred + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--gt is for .glb and .gltf output only"), std::string::npos) << r.error;
  EXPECT_FALSE(std::filesystem::exists(dir / "m.fbx"));
}

}  // namespace
}  // namespace ap
