// `avatarposer trackers` and `run --calibration / --positions`: the device poses of a real take
// (CMU 01_01) through the inverse of the XR device calibration, in the project frame and in
// OpenXR's, give back the take's joint poses through the calibration, and `run` on them gives
// the body of `run` on the joint poses; bad values are refused.
#include <gtest/gtest.h>

#include <sstream>
#include <string>
#include <vector>

#include "../run_command.h"
#include "runtime/calibration.h"
#include "runtime/coords.h"
#include "runtime/tracking_csv.h"

namespace ap {
namespace {

const char* kTake = "/usr/share/assimp/models/BVH/01_01.bvh";

test::CommandResult Tool(const std::string& args) {
  return test::RunCommand("'" + std::string(AP_BIN_DIR) + "/avatarposer' " + args + " >/dev/null");
}

// The numbers of a CSV without its header line, one vector per line.
std::vector<std::vector<double>> ReadNumbers(const std::string& path) {
  std::istringstream in(test::Slurp(path));
  std::string line;
  std::getline(in, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::istringstream fields(line);
    for (std::string f; std::getline(fields, f, ',');) row.push_back(std::stod(f));
    rows.push_back(row);
  }
  return rows;
}

TEST(Trackers, DevicePosesGoBackThroughTheCalibrationToTheSameBody) {
  test::TempDir dir;
  const std::string joints = dir / "joints.csv", devices = dir / "devices.csv",
                    openxr = dir / "openxr.csv";
  ASSERT_EQ(Tool(std::string("trackers ") + kTake + " --out '" + joints + "'").exit_code, 0);
  test::CommandResult r =
      Tool(std::string("trackers ") + kTake + " --devices xr --out '" + devices + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  r = Tool(std::string("trackers ") + kTake + " --devices xr --coords openxr --out '" + openxr +
           "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const TrackingData j = ReadTrackingCsv(joints), d = ReadTrackingCsv(devices),
                     x = ReadTrackingCsv(openxr);
  ASSERT_GT(j.frames.size(), 2000u);
  ASSERT_EQ(d.frames.size(), j.frames.size());
  ASSERT_EQ(x.frames.size(), j.frames.size());
  const Calibration xr;
  double head_offset = 0, back = 0, converted = 0;
  for (std::size_t f = 0; f < j.frames.size(); f += 7) {
    const TrackerFrame joint_poses = xr.DevicesToJoints(d.frames[f]);
    head_offset = std::max(
        head_offset, (d.frames[f].trackers[0].position - j.frames[f].trackers[0].position).norm());
    for (int i = 0; i < 3; ++i) {
      back = std::max(back,
                      (joint_poses.trackers[i].position - j.frames[f].trackers[i].position).norm());
      back = std::max(
          back, joint_poses.trackers[i].rotation.angularDistance(j.frames[f].trackers[i].rotation));
      converted =
          std::max(converted, (ConvertPosition(Coords::kOpenXr, x.frames[f].trackers[i].position) -
                               d.frames[f].trackers[i].position)
                                  .norm());
    }
  }
  EXPECT_GT(head_offset, 0.10);  // the headset sits in front of the head joint (7 and 9 cm)
  EXPECT_LT(back, 1e-5);         // the CSV's 7 digits
  EXPECT_LT(converted, 1e-5);

  const std::string a = dir / "a.csv", b = dir / "b.csv";
  r = Tool("run --input '" + joints + "' --out '" + (dir / "a.bvh") + "' --positions '" + a + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  r = Tool("run --input '" + devices + "' --calibration xr --out '" + (dir / "b.bvh") +
           "' --positions '" + b + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const auto pa = ReadNumbers(a), pb = ReadNumbers(b);
  ASSERT_GT(pa.size(), 1000u);
  ASSERT_EQ(pa.size(), pb.size());
  double worst = 0;
  for (std::size_t f = 0; f < pa.size(); ++f) {
    ASSERT_EQ(pa[f].size(), 1u + 66u);
    for (std::size_t k = 0; k < pa[f].size(); ++k)
      worst = std::max(worst, std::abs(pa[f][k] - pb[f][k]));
  }
  EXPECT_LT(worst, 1e-3);  // metres; the devices' CSV rounding only
  // Without the calibration the devices are taken for the joints: another body.
  r = Tool("run --input '" + devices + "' --out '" + (dir / "c.bvh") + "' --positions '" +
           (dir / "c.csv") + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_GT(std::abs(ReadNumbers(dir / "c.csv")[500][1 + 3 * 15 + 2] - pa[500][1 + 3 * 15 + 2]),
            0.02);
}

TEST(Trackers, BadValuesAreRefused) {
  test::TempDir dir;
  const std::string out = dir / "t.csv";
  EXPECT_EQ(
      Tool(std::string("trackers ") + kTake + " --coords sideways --out '" + out + "'").exit_code,
      2);
  EXPECT_EQ(Tool(std::string("trackers ") + kTake + " --trackers 5 --out '" + out + "'").exit_code,
            2);
  test::CommandResult r = Tool(std::string("trackers ") + kTake + " --devices '" +
                               (dir / "missing.json") + "' --out '" + out + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("missing.json"), std::string::npos) << r.error;
  r = Tool(std::string("run --input ") + kTake + " --calibration xr --out '" + (dir / "b.bvh") +
           "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--calibration needs a CSV input"), std::string::npos) << r.error;
  ASSERT_EQ(Tool(std::string("trackers ") + kTake + " --out '" + out + "'").exit_code, 0);
  r = Tool("run --input '" + out + "' --calibration '" + (dir / "nope.json") + "' --out '" +
           (dir / "b.bvh") + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("nope.json"), std::string::npos) << r.error;
}

}  // namespace
}  // namespace ap
