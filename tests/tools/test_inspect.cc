// `avatarposer inspect`: runs the built binary (AP_BIN_DIR) on BVH files and checks its JSON
// and text against what the files say.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>

#include "../file_fixtures.h"
#include "../run_command.h"

namespace {

namespace fs = std::filesystem;

using ap::test::CommandResult;

// Runs `avatarposer args`, capturing stdout and stderr.
CommandResult Inspect(const std::string& args) {
  return ap::test::RunCommand(std::string("'") + AP_BIN_DIR + "/avatarposer' " + args);
}

// Independent of the parser: joint names after ROOT/JOINT, and the Frames: value.
struct Expected {
  std::vector<std::string> joints;
  long frames = -1;
  double frame_time = 0;
};
Expected ScanText(const std::string& path) {
  Expected e;
  std::istringstream in(ap::test::Slurp(path));
  std::string line;
  const std::regex joint(R"(^\s*(ROOT|JOINT)\s+(\S+)\s*$)");
  std::smatch m;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (std::regex_match(line, m, joint)) e.joints.push_back(m[2]);
    if (line.rfind("Frames:", 0) == 0) e.frames = std::stol(line.substr(7));
    if (line.rfind("Frame Time:", 0) == 0) e.frame_time = std::stod(line.substr(11));
  }
  return e;
}

void CheckJson(const std::string& path, const nlohmann::json& j, const Expected& e) {
  EXPECT_EQ(j.at("file"), path);
  EXPECT_EQ(j.at("format"), "bvh");
  EXPECT_EQ(j.at("num_frames").get<long>(), e.frames);
  EXPECT_NEAR(j.at("fps").get<double>(), 1.0 / e.frame_time, 1e-9);
  EXPECT_NEAR(j.at("duration").get<double>(), static_cast<double>(e.frames) * e.frame_time, 1e-9);
  ASSERT_EQ(j.at("num_joints").get<std::size_t>(), e.joints.size());
  const auto& joints = j.at("joints");
  ASSERT_EQ(joints.size(), e.joints.size());
  for (std::size_t k = 0; k < e.joints.size(); ++k) {
    EXPECT_EQ(joints[k].at("name"), e.joints[k]);
    EXPECT_EQ(joints[k].at("index"), k);
    EXPECT_EQ(joints[k].at("offset").size(), 3u);
  }
  EXPECT_TRUE(joints[0].at("parent").is_null());
  EXPECT_EQ(joints[0].at("parent_index"), -1);
}

TEST(Inspect, JsonOfCmu0101) {
  const std::string path = "/usr/share/assimp/models/BVH/01_01.bvh";
  if (!fs::exists(path)) GTEST_SKIP() << path << " not installed";
  const CommandResult r = Inspect("inspect '" + path + "' --json");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const nlohmann::json j = nlohmann::json::parse(r.output);
  const Expected e = ScanText(path);
  ASSERT_EQ(e.frames, 2752);  // the file's header
  ASSERT_EQ(e.joints.size(), 31u);
  CheckJson(path, j, e);
  const auto& joints = j.at("joints");
  EXPECT_EQ(joints[0].at("name"), "Hips");
  EXPECT_EQ(joints[0].at("channels"), nlohmann::json({"Xposition", "Yposition", "Zposition",
                                                      "Zrotation", "Yrotation", "Xrotation"}));
  EXPECT_EQ(joints[1].at("parent"), "Hips");
  EXPECT_EQ(joints[1].at("channels").size(), 3u);
  EXPECT_EQ(j.at("num_channels"), 6 + 30 * 3);
  // LeftToeBase ends in an End Site at 0 0 1.18966 (the file's).
  EXPECT_EQ(joints[5].at("name"), "LeftToeBase");
  EXPECT_NEAR(joints[5].at("end_site")[2].get<double>(), 1.18966, 1e-12);
  EXPECT_TRUE(joints[4].at("end_site").is_null());
}

class InspectFile : public ::testing::Test {
 protected:
  void SetUp() override {
    std::ofstream(path_) << "HIERARCHY\nROOT root\n{\n OFFSET 1 2 3\n CHANNELS 6 Xposition "
                            "Yposition Zposition Zrotation Xrotation Yrotation\n JOINT child\n "
                            "{\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  "
                            "End Site\n  {\n   OFFSET 0 5 0\n  }\n }\n}\nMOTION\nFrames: 4\nFrame "
                            "Time: 0.04\n"
                         << "0 0 0 0 0 0 0 0 0\n1 1 1 1 1 1 1 1 1\n2 2 2 2 2 2 2 2 2\n"
                            "3 3 3 3 3 3 3 3 3\n";
  }
  const ap::test::TempDir dir_{"ap_inspect"};
  const std::string path_ = dir_ / "x.bvh";
};

TEST_F(InspectFile, JsonAndFpsOverride) {
  CommandResult r = Inspect("inspect '" + path_ + "' --json");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  nlohmann::json j = nlohmann::json::parse(r.output);
  CheckJson(path_, j, ScanText(path_));
  EXPECT_EQ(j.at("num_frames"), 4);
  EXPECT_DOUBLE_EQ(j.at("fps").get<double>(), 25.0);
  EXPECT_EQ(j.at("joints")[1].at("parent"), "root");
  EXPECT_EQ(j.at("joints")[1].at("depth"), 1);
  EXPECT_EQ(j.at("joints")[1].at("end_site"), nlohmann::json({0.0, 5.0, 0.0}));
  EXPECT_EQ(j.at("joints")[0].at("offset"), nlohmann::json({1.0, 2.0, 3.0}));
  EXPECT_EQ(j.at("fps_overridden"), false);
  EXPECT_EQ(j.at("unit_guess"), "cmu-asf");
  EXPECT_DOUBLE_EQ(j.at("rest_size").get<double>(), 15.0);
  EXPECT_DOUBLE_EQ(j.at("metres_per_unit").get<double>(), 0.0254 / 0.45);

  r = Inspect("inspect '" + path_ + "' --json --fps 100");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  j = nlohmann::json::parse(r.output);
  EXPECT_DOUBLE_EQ(j.at("fps").get<double>(), 100.0);
  EXPECT_DOUBLE_EQ(j.at("header_fps").get<double>(), 25.0);
  EXPECT_DOUBLE_EQ(j.at("duration").get<double>(), 0.04);
  EXPECT_EQ(j.at("fps_overridden"), true);
}

TEST_F(InspectFile, Text) {
  const CommandResult r = Inspect("inspect '" + path_ + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("2 joints, 9 channels per frame"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("frames:     4\n"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("frame rate: 25 Hz"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("duration:   0.16 s"), std::string::npos) << r.output;
  // 15 units from the root to the End Site: of the units the guess knows, the CMU-ASF one comes
  // nearest a person's size.
  EXPECT_NE(r.output.find("size:       15 units at rest; unit cmu-asf (0.0564444 m) makes it "
                          "0.846667 m\n"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("\n  root  [6: Xposition Yposition Zposition Zrotation Xrotation "
                          "Yrotation]  offset 1 2 3\n    child  [3: Zrotation Xrotation "
                          "Yrotation]  offset 0 10 0\n      End Site  offset 0 5 0\n"),
            std::string::npos)
      << r.output;
}

// Frame rates no file or device has are usage errors that name the option (1e300 once wrote
// 1 frame of 1376, -5 silently became 60).
TEST(Inspect, RunRefusesAbsurdFrameRates) {
  const std::string in = std::string(AP_SOURCE_DIR) + "/README.md";  // never read
  for (const char* fps : {"1e300", "1e-300", "-5", "0"}) {
    const CommandResult r = Inspect("run --input '" + in + "' --out /tmp/never.bvh --fps " + fps);
    EXPECT_EQ(r.exit_code, 2) << fps;
    EXPECT_NE(r.error.find("--fps"), std::string::npos) << fps << ": " << r.error;
  }
  const CommandResult r =
      Inspect("run --input '" + in + "' --out /tmp/never.bvh --fps-override 1e9");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--fps-override"), std::string::npos) << r.error;
}

// serve's body sizes are checked (0, -1 and nan were once ignored silently).
TEST(Inspect, ServeRefusesImplausibleSizes) {
  for (const char* bad :
       {"--height 0", "--height -1", "--height nan", "--height 1.8 --arm-span 9"}) {
    // --duration 1 --port 0 --osc-port 0: a size let through would end the run, not hang it.
    const CommandResult r = Inspect(
        std::string("serve --duration 1 --port 0 --osc-port 0 --no-vrchat --no-vmc ") + bad);
    EXPECT_EQ(r.exit_code, 2) << bad;
    EXPECT_TRUE(r.error.find("--height") != std::string::npos ||
                r.error.find("--arm-span") != std::string::npos)
        << bad << ": " << r.error;
  }
}

// Past `ulimit -f` a write is an error message and exit 1, the old file stays as it was and no
// temporary is left (the tool died of SIGXFSZ with a 0600 OUT.tmp-XXXXXX behind).
TEST(Inspect, AFileSizeLimitIsAnErrorNotASignal) {
  const ap::test::TempDir dir("ap_ulimit");
  const std::string out = dir / "r.bvh";
  std::ofstream(out) << "old";
  const CommandResult r = ap::test::RunCommand(
      "ulimit -f 20; '" + std::string(AP_BIN_DIR) +
      "/avatarposer' retarget /usr/share/assimp/models/BVH/01_01.bvh '" + out + "'");
  ASSERT_NE(r.exit_code, -1) << "killed by a signal";
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("File too large"), std::string::npos) << r.error;
  EXPECT_EQ(ap::test::Slurp(out), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

// An unknown flag is named, even when a required option is missing too ("run --bogus" once
// answered "--input is required"); a missing required option alone is still named.
TEST(Inspect, AnUnknownFlagIsNamedBeforeAMissingOption) {
  CommandResult r = Inspect("run --bogus");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--bogus"), std::string::npos) << r.error;
  r = Inspect("run");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--input is required"), std::string::npos) << r.error;
  r = Inspect("train --bogus 3");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--bogus"), std::string::npos) << r.error;
}

TEST(Inspect, ErrorsAndHelp) {
  CommandResult r = Inspect("inspect /nonexistent/x.bvh");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("/nonexistent/x.bvh"), std::string::npos) << r.error;
  r = Inspect("inspect");
  EXPECT_EQ(r.exit_code, 2);
  r = Inspect("inspect x.bvh --fps -3");
  EXPECT_EQ(r.exit_code, 2);
  r = Inspect("inspect --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("--json"), std::string::npos);
  EXPECT_NE(r.output.find("Example"), std::string::npos);
  // A malformed file: exit 1 and the line of the problem.
  const ap::test::TempDir dir("ap_inspect_bad");
  const std::string bad = dir / "bad.bvh";
  std::ofstream(bad) << "HIERARCHY\nROOT r\n{\n OFFSET 0 0 x\n";
  r = Inspect("inspect '" + bad + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find(bad + ":4: bad number 'x'"), std::string::npos) << r.error;
}

}  // namespace
