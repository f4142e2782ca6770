// `make demo`'s path (scripts/demo.sh) end to end with the built tool and the shipped model:
// the real CMU take of assimp-testmodels in, the predicted BVH, the check PNG and the viewer page
// written, the accuracy against the take's own body and the per-frame time printed.
#include <gtest/gtest.h>

#include <filesystem>
#include <regex>
#include <string>

#include "../run_command.h"

namespace {

namespace fs = std::filesystem;

TEST(Demo, WritesTheBodyAndTheViewerAndPrintsTheAccuracy) {
  const char* take = "/usr/share/assimp/models/BVH/01_01.bvh";
  ASSERT_TRUE(fs::exists(take)) << take << " is missing: apt-get install assimp-testmodels "
                                << "(scripts/install-deps.sh does)";
  const ap::test::TempDir dir("ap_demo");
  const fs::path out = dir / "out";
  const ap::test::CommandResult r =
      ap::test::RunCommand("BIN='" + std::string(AP_BIN_DIR) + "' OUT='" + out.string() +
                           "' bash '" + AP_SOURCE_DIR + "/scripts/demo.sh' 2>&1");
  const std::string& s = r.output;
  ASSERT_EQ(r.exit_code, 0) << s;
  for (const char* f : {"01_01-avatarposer.bvh", "01_01-avatarposer.png", "viewer.html"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f << "\n" << s;
    EXPECT_GT(fs::file_size(out / f), 1000u) << f;
  }
  // The accuracy against the take's own body and the time per frame, with numbers.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(s, m, std::regex(R"(MPJPE ([0-9.]+) cm)"))) << s;
  const double mpjpe = std::stod(m[1]);
  EXPECT_GT(mpjpe, 0.5);  // another rig, another actor: not a copy of the take
  EXPECT_LT(mpjpe, 30.0);
  EXPECT_TRUE(std::regex_search(s, std::regex(R"([0-9.]+ us per model frame)"))) << s;
  EXPECT_TRUE(std::regex_search(s, std::regex(R"(hands ([0-9.]+) cm)"))) << s;
}

// A four-input model on a BVH take reads the take's pelvis as its fourth tracker, and standing
// the body on it (--pelvis on, the default) brings it closer to the take's than hanging it under
// the head (off): 4.3 against 7.2 cm when this test was written.
TEST(Demo, AFourInputModelStandsOnTheTakesPelvis) {
  const char* take = "/usr/share/assimp/models/BVH/01_01.bvh";
  ASSERT_TRUE(fs::exists(take)) << take << " is missing: apt-get install assimp-testmodels";
  const ap::test::TempDir dir("ap_demo4");
  double mpjpe[2] = {0, 0};
  for (int off = 0; off < 2; ++off) {
    const ap::test::CommandResult r = ap::test::RunCommand(
        "'" + std::string(AP_BIN_DIR) + "/avatarposer' run --model '" + AP_SOURCE_DIR +
        "/models/avatarposer-4input.safetensors' --input " + take + " --pelvis " +
        (off ? "off" : "on") + " --out '" + std::string(dir / "out.bvh") + "' 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    std::smatch m;
    ASSERT_TRUE(std::regex_search(r.output, m, std::regex(R"(MPJPE ([0-9.]+) cm)"))) << r.output;
    mpjpe[off] = std::stod(m[1]);
  }
  EXPECT_GT(mpjpe[0], 0.5);
  EXPECT_LT(mpjpe[0], 0.8 * mpjpe[1]) << "pelvis on " << mpjpe[0] << " cm, off " << mpjpe[1];
}

}  // namespace
