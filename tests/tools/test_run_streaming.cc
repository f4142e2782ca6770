// `run` writes its BVH and --positions as the frames come: the streamed BVH has the bytes of the
// whole-take writer (BvhStreamWriter against WriteBvh; `run` against its own --fps 60 path on a
// real take), memory stays flat on a long tracking CSV (peak RSS of 200,000 frames against
// 2,000), a failed run leaves the old files and no temporary; the tracking CSV read frame by
// frame gives ParseTrackingCsv's frames and errors.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "../motion_fixtures.h"
#include "../run_command.h"
#include "core/error.h"
#include "io/bvh.h"
#include "runtime/tracking_csv.h"

extern char** environ;

namespace ap {
namespace {

const char* kTake = "/usr/share/assimp/models/BVH/01_01.bvh";
const std::string kTool = std::string(AP_BIN_DIR) + "/avatarposer";

test::CommandResult Tool(const std::string& args) {
  return test::RunCommand("'" + kTool + "' " + args + " >/dev/null");
}

// The names in a folder.
std::set<std::string> Names(const std::string& dir) {
  std::set<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    names.insert(e.path().filename().string());
  return names;
}

// Runs the tool with `args` (stdout to /dev/null) and returns its peak resident set in KB from
// wait4 (this child alone), or -1 when it did not exit with 0.
long PeakRssKb(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  std::string tool = kTool;
  argv.push_back(tool.data());
  std::vector<std::string> copy = args;
  for (std::string& a : copy) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  pid_t pid;
  const int err = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (err != 0) return -1;
  int status = 0;
  struct rusage ru {};
  if (::wait4(pid, &status, 0, &ru) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
    return -1;
  return ru.ru_maxrss;
}

// A tracking CSV of `frames` frames at 60 Hz: a head swaying and nodding, hands circling.
void WriteSyntheticTracking(const std::string& path, std::size_t frames) {
  std::ofstream out(path);
  out << "time,head_px,head_py,head_pz,head_qw,head_qx,head_qy,head_qz,lwrist_px,lwrist_py,"
         "lwrist_pz,lwrist_qw,lwrist_qx,lwrist_qy,lwrist_qz,rwrist_px,rwrist_py,rwrist_pz,"
         "rwrist_qw,rwrist_qx,rwrist_qy,rwrist_qz\n";
  char line[512];
  for (std::size_t f = 0; f < frames; ++f) {
    const double t = static_cast<double>(f) / 60.0, a = 0.2 * std::sin(0.7 * t);
    const double c = std::cos(t), s = std::sin(t);
    std::snprintf(
        line, sizeof line,
        "%.6f,%.7g,%.7g,%.7g,%.7g,%.7g,0,0,%.7g,%.7g,%.7g,1,0,0,0,%.7g,%.7g,%.7g,1,0,0,0\n", t,
        0.05 * s, 1.6 + 0.02 * c, 0.03 * c, std::cos(a), std::sin(a), 0.45 + 0.1 * c, 1.2 + 0.1 * s,
        0.2, -0.45 - 0.1 * s, 1.2 + 0.1 * c, 0.2);
    out << line;
  }
}

TEST(BvhStreamWriter, WritesTheBytesOfTheWholeTakeWriter) {
  test::TempDir dir;
  // 5,000 frames: more than one block of frame lines (1 MB) goes through the temporary file.
  const Motion m = test::RandomSmplMotion(5000, 60, 7);
  for (const BvhPositionChannels positions :
       {BvhPositionChannels::kRootOnly, BvhPositionChannels::kAll}) {
    BvhWriteOptions o;
    o.positions = positions;
    o.precision = positions == BvhPositionChannels::kAll ? 17 : 6;
    o.scale = 100;
    WriteBvh(dir / "whole.bvh", m, o);
    BvhStreamWriter w(dir / "stream.bvh", m.skeleton, m.fps, o);
    const std::size_t J = smpl::kNumJoints;
    std::size_t f = 0;
    for (const std::size_t n : {std::size_t{1}, std::size_t{3}, m.num_frames - 4}) {
      Motion part;
      part.skeleton = m.skeleton;
      part.num_frames = n;
      part.rotations.assign(m.rotations.begin() + f * J, m.rotations.begin() + (f + n) * J);
      part.translations.assign(m.translations.begin() + f * J,
                               m.translations.begin() + (f + n) * J);
      w.Append(part);
      f += n;
    }
    EXPECT_EQ(w.num_frames(), m.num_frames);
    w.Commit();
    const std::string whole = test::Slurp(dir / "whole.bvh");
    EXPECT_GT(whole.size(), 1u << 20);
    EXPECT_TRUE(test::Slurp(dir / "stream.bvh") == whole) << "positions " << int(positions);
  }
  // kRootOnly is what the default (kAnimated) writes when only the root moves.
  WriteBvh(dir / "animated.bvh", m);
  BvhWriteOptions root;
  root.positions = BvhPositionChannels::kRootOnly;
  BvhStreamWriter w(dir / "root.bvh", m.skeleton, m.fps, root);
  w.Append(m);
  w.Commit();
  EXPECT_TRUE(test::Slurp(dir / "root.bvh") == test::Slurp(dir / "animated.bvh"));
  EXPECT_EQ(Names(dir.path()),
            (std::set<std::string>{"whole.bvh", "stream.bvh", "animated.bvh", "root.bvh"}));
}

TEST(BvhStreamWriter, AnUncommittedOrFailedWriteLeavesTheOldFileAndNoTemporary) {
  test::TempDir dir;
  const std::string path = dir / "out.bvh";
  std::ofstream(path) << "old";
  const Motion m = test::RandomSmplMotion(3000, 60, 3);
  BvhWriteOptions o;
  o.positions = BvhPositionChannels::kRootOnly;
  {
    BvhStreamWriter w(path, m.skeleton, m.fps, o);
    w.Append(m);
  }  // destroyed without Commit
  EXPECT_EQ(test::Slurp(path), "old");
  EXPECT_EQ(Names(dir.path()), std::set<std::string>{"out.bvh"});

  Motion bad = m;
  bad.rotations[1000 * smpl::kNumJoints + 5](0, 0) = std::nan("");
  BvhStreamWriter w(path, m.skeleton, m.fps, o);
  try {
    w.Append(bad);
    ADD_FAILURE() << "a non-finite rotation was written";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": cannot write BVH: frame 1000, joint"),
              std::string::npos)
        << e.what();
  }
  Motion other = m;
  other.rotations.pop_back();
  EXPECT_THROW(w.Append(other), Error);  // rotations of fewer joints than the skeleton's

  // The default kAnimated cannot be streamed: its channels depend on every frame.
  EXPECT_THROW(BvhStreamWriter(path, m.skeleton, m.fps), Error);
  EXPECT_THROW(BvhStreamWriter(dir / "missing/out.bvh", m.skeleton, m.fps, o), Error);
  EXPECT_EQ(test::Slurp(path), "old");
}

TEST(TrackingCsvReader, GivesTheFramesAndErrorsOfParseTrackingCsv) {
  test::TempDir dir;
  const std::string row = "0.5,0,1.6,0,1,0,0,0,0.3,1.2,0.2,1,0,0,0,-0.3,1.2,0.2,1,0,0,0";
  const std::string text = "time,a,b\r\n# a comment\n\n" + row + "\r\n1.0,,,,,,,," +
                           row.substr(row.find(",0.3,") + 1) + "\n" + row;  // no final newline
  std::ofstream(dir / "in.csv") << text;
  const TrackingData whole = ParseTrackingCsv(text, dir / "in.csv");
  TrackingCsvReader reader(dir / "in.csv");
  TrackerFrame f;
  std::size_t n = 0;
  while (reader.Next(&f)) {
    ASSERT_LT(n, whole.frames.size());
    const TrackerFrame& w = whole.frames[n++];
    EXPECT_EQ(f.time, w.time);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(f.trackers[i].valid, w.trackers[i].valid);
      if (w.trackers[i].valid) {
        EXPECT_EQ(f.trackers[i].position, w.trackers[i].position);
      }
    }
  }
  EXPECT_EQ(n, 3u);
  EXPECT_EQ(reader.num_trackers(), 3);

  for (const std::string& bad :
       {row + "\n" + row + ",1\n", row + "\n1.0,x\n", std::string("# nothing\n")}) {
    std::ofstream(dir / "bad.csv") << bad;
    std::string want, got;
    try {
      ReadTrackingCsv(dir / "bad.csv");
    } catch (const Error& e) {
      want = e.what();
    }
    try {
      TrackingCsvReader r(dir / "bad.csv");
      while (r.Next(&f)) {
      }
    } catch (const Error& e) {
      got = e.what();
    }
    EXPECT_FALSE(want.empty());
    EXPECT_EQ(got, want);
  }
  EXPECT_THROW(TrackingCsvReader(dir / "missing.csv"), Error);
}

TEST(RunStreaming, TheStreamedBvhOfARealTakeIsTheWholeTakeWritersAndPositionsMatchIt) {
  test::TempDir dir;
  const std::string streamed = dir / "streamed.bvh", whole = dir / "whole.bvh",
                    positions = dir / "positions.csv";
  test::CommandResult r = Tool(std::string("run --input ") + kTake + " --out '" + streamed +
                               "' --positions '" + positions + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  // --fps 60 is the whole-take path: the take kept, resampled to the rate it has (unchanged)
  // and written by WriteBvh at the end, as `run` did before it streamed.
  r = Tool(std::string("run --input ") + kTake + " --fps 60 --out '" + whole + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const std::string bytes = test::Slurp(streamed);
  EXPECT_NE(bytes.find("\nFrames: 1376\n"), std::string::npos);
  EXPECT_TRUE(bytes == test::Slurp(whole));

  // Every line of --positions is the BVH's frame through FK (the BVH's 6 digits apart).
  const Motion m = ReadBvhMotion(streamed);
  const std::vector<Vec3> p = test::JointPositions(m);
  std::vector<int> file_index;  // SMPL joint -> its index in the file's (depth-first) order
  for (const std::string& name : Smpl22().names) file_index.push_back(m.skeleton.Find(name));
  std::istringstream in(test::Slurp(positions));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line.substr(0, 23), "time,pelvis_x,pelvis_y,");
  std::size_t f = 0;
  double worst = 0;
  for (; std::getline(in, line); ++f) {
    std::vector<double> v;
    std::istringstream fields(line);
    for (std::string x; std::getline(fields, x, ',');) v.push_back(std::stod(x));
    ASSERT_EQ(v.size(), 1u + 3 * smpl::kNumJoints);
    ASSERT_LT(f, m.num_frames);
    for (int j = 0; j < smpl::kNumJoints; ++j)
      worst = std::max(worst, (Vec3(v[1 + 3 * j], v[2 + 3 * j], v[3 + 3 * j]) -
                               p[f * smpl::kNumJoints + file_index[j]])
                                  .norm());
  }
  EXPECT_EQ(f, m.num_frames);
  EXPECT_LT(worst, 1e-3);
}

TEST(RunStreaming, MemoryDoesNotGrowWithTheTakesLength) {
  test::TempDir dir;
  WriteSyntheticTracking(dir / "short.csv", 2000);
  WriteSyntheticTracking(dir / "long.csv", 200000);
  long peak[2];
  int i = 0;
  for (const char* name : {"short", "long"}) {
    peak[i++] =
        PeakRssKb({"run", "--method", "ik-only", "--input", dir / (name + std::string(".csv")),
                   "--out", dir / (name + std::string(".bvh")), "--positions",
                   dir / (name + std::string(".pos.csv"))});
  }
  ASSERT_GT(peak[0], 0) << "run failed";
  ASSERT_GT(peak[1], 0) << "run failed";
  // Before it streamed, 200,000 frames peaked at 1.1 GB (2,000 at 21 MB).
  EXPECT_LT(peak[1], peak[0] + 16 * 1024)
      << "peak RSS " << peak[0] << " KB for 2,000 frames, " << peak[1] << " KB for 200,000";
  const auto lines = [&](const std::string& name) {
    const std::string s = test::Slurp(dir / name);
    return std::count(s.begin(), s.end(), '\n');
  };
  EXPECT_NE(test::Slurp(dir / "long.bvh").find("\nFrames: 200000\n"), std::string::npos);
  EXPECT_EQ(lines("long.bvh") - lines("short.bvh"), 198000);
  EXPECT_EQ(lines("long.pos.csv"), 200001);
}

TEST(RunStreaming, AFailedRunLeavesTheOldFilesAndNoTemporary) {
  test::TempDir dir;
  WriteSyntheticTracking(dir / "in.csv", 3000);
  {
    std::ofstream(dir / "in.csv", std::ios::app) << "50.1,x\n";  // a bad line after 3,000 frames
  }
  std::ofstream(dir / "out.bvh") << "old body";
  std::ofstream(dir / "pos.csv") << "old positions";
  const std::string args = "run --method ik-only --input '" + (dir / "in.csv") + "' --out '" +
                           (dir / "out.bvh") + "' --positions '" + (dir / "pos.csv") + "'";
  test::CommandResult r = Tool(args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("in.csv:3002: bad number 'x'"), std::string::npos) << r.error;
  // A file size limit the output passes (ulimit -f counts KB): the write fails, not the process.
  WriteSyntheticTracking(dir / "in.csv", 3000);
  r = test::RunCommand("ulimit -f 256; '" + kTool + "' " + args + " >/dev/null");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("cannot write (write: File too large)"), std::string::npos) << r.error;
  EXPECT_EQ(test::Slurp(dir / "out.bvh"), "old body");
  EXPECT_EQ(test::Slurp(dir / "pos.csv"), "old positions");
  EXPECT_EQ(Names(dir.path()), (std::set<std::string>{"in.csv", "out.bvh", "pos.csv"}));
  // Without --positions the BVH's own temporary file is the one that hits the limit.
  r = test::RunCommand("ulimit -f 256; '" + kTool + "' run --method ik-only --input '" +
                       (dir / "in.csv") + "' --out '" + (dir / "out.bvh") + "' >/dev/null");
  EXPECT_NE(r.error.find("out.bvh: cannot write (write: File too large)"), std::string::npos)
      << r.error;
  EXPECT_EQ(test::Slurp(dir / "out.bvh"), "old body");
  EXPECT_EQ(Names(dir.path()), (std::set<std::string>{"in.csv", "out.bvh", "pos.csv"}));
}

}  // namespace
}  // namespace ap
