// `avatarposer prepare --amass-root`: the AMASS protocols end to end on generated AMASS .npz files
// placed at real split-list paths in a temp dir, with small split lists of the real format. The
// written datasets are read back here with an independent reader (header JSON + float32 data) and
// checked: sequence names and order, frame counts at 60 Hz (120 Hz halved, 60 Hz kept, 100 Hz
// resampled), local rotations against the files' poses, train/test disjointness per fold, the
// summary; the errors (missing root, files, subset folders, overlapping lists, usage); the
// subset aliases of newer AMASS releases; the real split lists' sizes. Then `avatarposer eval`
// with the shipped model and a tiny `avatarposer train` (skipped without the trainer) + eval on
// the generated test sets. AP_TEST_AVATARPOSER=/path/to/avatarposer tests another build's binary;
// AP_TEST_TRAINER=/path/to/avatarposer trains with another build's (one with libtorch).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "../motion_fixtures.h"
#include "../run_command.h"
#include "io/npy.h"

namespace ap {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// The binary under test, and the one that trains (another build's, e.g. one with libtorch).
std::string Binary() {
  const char* env = std::getenv("AP_TEST_AVATARPOSER");
  return env && *env ? env : std::string(AP_BIN_DIR) + "/avatarposer";
}
std::string TrainerBinary() {
  const char* env = std::getenv("AP_TEST_TRAINER");
  return env && *env ? env : Binary();
}

using test::CommandResult;

// Runs `avatarposer args` (or another binary), capturing stdout and stderr.
CommandResult RunTool(const std::string& args, const std::string& binary = Binary()) {
  return test::RunCommand("'" + binary + "' " + args);
}

// A prepared dataset read independently of offline/dataset.h (docs/dataset-format.md).
struct Apds {
  json header;
  std::vector<float> data;
  std::vector<std::string> names;
  std::vector<std::size_t> frames;
  // Row `frame` of array `array` of sequence `seq`.
  const float* Row(std::size_t seq, const std::string& array, std::size_t frame) const {
    std::size_t at = header["sequences"][seq]["offset"].get<std::size_t>();
    for (const json& a : header["arrays"]) {  // [name, width] pairs
      const std::size_t width = a.at(1).get<std::size_t>();
      if (a.at(0) == array) return data.data() + at + frame * width;
      at += frames[seq] * width;
    }
    ADD_FAILURE() << "no array " << array;
    return nullptr;
  }
};

Apds ReadApds(const std::string& path) {
  const std::string bytes = ap::test::Slurp(path);
  Apds d;
  if (bytes.size() < 16 || bytes.compare(0, 8, "APDSET01") != 0) {
    ADD_FAILURE() << path << ": not a prepared dataset";
    return d;
  }
  std::uint64_t len = 0;
  std::memcpy(&len, bytes.data() + 8, 8);
  d.header = json::parse(bytes.substr(16, len));
  const std::size_t n = d.header["total_floats"].get<std::size_t>();
  EXPECT_EQ(bytes.size(), 16 + len + 4 * n) << path;
  d.data.resize(n);
  std::memcpy(d.data.data(), bytes.data() + 16 + len, 4 * n);
  for (const json& s : d.header["sequences"]) {
    d.names.push_back(s["name"]);
    d.frames.push_back(s["frames"]);
  }
  return d;
}

// Smooth motion: the body upright (AMASS is Z-up: root +90 degrees about X) and turning a little,
// every other pose component a sine of its own phase (|value| <= 0.3 rad), the root walking
// along the Z-up world's +Y at 1 m/s.
test::AmassArrays SmoothAmassArrays(std::size_t frames, double fps, unsigned seed) {
  test::AmassArrays s = test::RandomAmassArrays(frames, 156, seed, fps);
  for (std::size_t f = 0; f < frames; ++f) {
    const double t = static_cast<double>(f) / fps;
    double* p = s.poses.data() + f * 156;
    for (std::size_t k = 0; k < 156; ++k)
      p[k] = 0.3 * std::sin(2.0 * t + 0.7 * static_cast<double>(k + seed));
    p[0] = 1.5707963267948966 + 0.1 * std::sin(t);
    p[1] = 0.0;
    p[2] = 0.2 * std::sin(0.5 * t);
    s.trans[f * 3 + 0] = 0.1 * std::sin(t);
    s.trans[f * 3 + 1] = t;
    s.trans[f * 3 + 2] = 0.0;
  }
  return s;
}

// Entries of the real split lists (../shared/data/splits/amass-protocol1), a few per list.
const std::map<std::string, std::map<std::string, std::vector<std::string>>> kLists = {
    {"CMU",
     {{"train", {"CMU/142/142_04_poses.npz", "CMU/142/142_09_poses.npz"}},
      {"test", {"CMU/142/142_19_poses.npz"}}}},
    {"BioMotionLab_NTroje",
     {{"train",
       {"BioMotionLab_NTroje/rub098/0029_jumping2_poses.npz",
        "BioMotionLab_NTroje/rub098/0023_throwing_hard2_poses.npz"}},
      {"test", {"BioMotionLab_NTroje/rub098/0004_motorcycle_poses.npz"}}}},
    {"MPI_HDM05",
     {{"train", {"MPI_HDM05/dg/HDM_dg_03-04_02_120_poses.npz"}},
      {"test", {"MPI_HDM05/dg/HDM_dg_05-02_01_120_poses.npz"}}}}};

// Source frames and rate of each generated file, and the frames expected at 60 Hz.
struct Take {
  std::size_t frames;
  double fps;
  std::size_t frames_60;
};
const std::map<std::string, Take> kTakes = {
    {"CMU/142/142_04_poses.npz", {161, 120, 81}},  // every second frame: (161 + 1) / 2
    {"CMU/142/142_09_poses.npz", {200, 120, 100}},
    {"CMU/142/142_19_poses.npz", {150, 120, 75}},
    {"BioMotionLab_NTroje/rub098/0029_jumping2_poses.npz", {90, 60, 90}},  // kept
    {"BioMotionLab_NTroje/rub098/0023_throwing_hard2_poses.npz", {131, 120, 66}},
    {"BioMotionLab_NTroje/rub098/0004_motorcycle_poses.npz", {140, 120, 70}},
    {"MPI_HDM05/dg/HDM_dg_03-04_02_120_poses.npz", {201, 100, 121}},  // 200 / 100 s x 60 + 1
    {"MPI_HDM05/dg/HDM_dg_05-02_01_120_poses.npz", {180, 120, 90}}};

class PrepareAmass : public ::testing::Test {
 protected:
  void SetUp() override {
    unsigned seed = 1;
    for (const auto& [entry, take] : kTakes) {
      fs::create_directories(fs::path(root_ / entry).parent_path());
      WriteNpz(root_ / entry, test::AmassArchive(SmoothAmassArrays(take.frames, take.fps, seed++)));
    }
    for (const auto& [subset, parts] : kLists)
      for (const auto& [part, entries] : parts) {
        fs::create_directories(splits_ / subset);
        std::ofstream list(splits_ / (subset + "/" + part + "_split.txt"));
        for (const std::string& e : entries) list << e << "\n";
      }
  }

  std::vector<std::string> Entries(const std::string& subset, const std::string& part) const {
    return kLists.at(subset).at(part);
  }
  std::vector<std::string> All(const std::string& subset) const {
    std::vector<std::string> v = Entries(subset, "train");
    for (const std::string& e : Entries(subset, "test")) v.push_back(e);
    return v;
  }
  std::string Prepare(const std::string& extra = "") const {
    return "prepare --amass-root '" + root_.path() + "' --splits '" + splits_.path() +
           "' --out-dir '" + out_.path() + "' --no-progress " + extra;
  }
  void ExpectSet(const std::string& name, const std::vector<std::string>& entries) const {
    SCOPED_TRACE(name);
    const Apds d = ReadApds(out_ / (name + ".apds"));
    EXPECT_EQ(d.header["fps"], 60.0);
    EXPECT_EQ(d.header["num_trackers"], 3);
    EXPECT_EQ(d.names, entries);
    ASSERT_EQ(d.frames.size(), entries.size());
    for (std::size_t i = 0; i < entries.size(); ++i)
      EXPECT_EQ(d.frames[i], kTakes.at(entries[i]).frames_60) << entries[i];
  }

  test::TempDir root_{"ap_amass_root"}, splits_{"ap_amass_splits"}, out_{"ap_amass_out"},
      tmp_{"ap_amass_tmp"};
};

std::vector<std::string> Concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

TEST_F(PrepareAmass, WritesP1AndTheThreeFolds) {
  const CommandResult r = RunTool(Prepare());
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("8 listed files, 0 missing, 8 datasets written"), std::string::npos)
      << r.output;
  // AMASS-P1: the train lists of the three subsets, then their test lists, in list order.
  ExpectSet("amass-p1-train",
            Concat(Concat(Entries("CMU", "train"), Entries("BioMotionLab_NTroje", "train")),
                   Entries("MPI_HDM05", "train")));
  ExpectSet("amass-p1-test",
            Concat(Concat(Entries("CMU", "test"), Entries("BioMotionLab_NTroje", "test")),
                   Entries("MPI_HDM05", "test")));
  EXPECT_NE(r.output.find("amass-p1-train.apds: 5 takes (BioMotionLab_NTroje 2, CMU 2, MPI_HDM05 "
                          "1), 458 frames, 0.00 hours, 0 skipped"),
            std::string::npos)
      << r.output;
  // Each fold: train on both lists of two subsets, test on both lists of the third.
  const std::map<std::string, std::string> folds = {
      {"cmu", "CMU"}, {"bmlrub", "BioMotionLab_NTroje"}, {"hdm05", "MPI_HDM05"}};
  for (const auto& [label, held_out] : folds) {
    std::vector<std::string> train;
    for (const std::string subset : {"CMU", "BioMotionLab_NTroje", "MPI_HDM05"})
      if (subset != held_out) train = Concat(train, All(subset));
    ExpectSet("amass-cross-" + label + "-train", train);
    ExpectSet("amass-cross-" + label + "-test", All(held_out));
    const Apds tr = ReadApds(out_ / ("amass-cross-" + label + "-train.apds"));
    const Apds te = ReadApds(out_ / ("amass-cross-" + label + "-test.apds"));
    std::set<std::string> names(tr.names.begin(), tr.names.end());
    for (const std::string& n : te.names) EXPECT_EQ(names.count(n), 0u) << n << " in both";
    names.insert(te.names.begin(), te.names.end());
    EXPECT_EQ(names.size(), kTakes.size());  // together, every file once
  }
  EXPECT_NE(r.output.find("amass-cross-hdm05-test.apds: 2 takes (MPI_HDM05 2), 211 frames"),
            std::string::npos)
      << r.output;

  // Content: local rotations are the files' body poses at the kept frames (120 Hz: every
  // second; 60 Hz: every one), root 0 included; the head row is a rotation.
  const Apds p1 = ReadApds(out_ / "amass-p1-train.apds");
  for (std::size_t seq : {std::size_t{0}, std::size_t{2}}) {
    const std::string& entry = p1.names[seq];
    const NpyArray poses = ReadNpz(root_ / entry).at("poses");
    const std::vector<double> p = poses.ToDoubles();
    const std::size_t step = kTakes.at(entry).fps == 120 ? 2 : 1;
    for (std::size_t f : {std::size_t{0}, std::size_t{7}, p1.frames[seq] - 1}) {
      const float* aa = p1.Row(seq, "local_aa", f);
      for (std::size_t j = 1; j < smpl::kNumJoints; ++j)
        for (std::size_t c = 0; c < 3; ++c)
          EXPECT_NEAR(aa[3 * j + c], p[f * step * 156 + 3 * j + c], 1e-5)
              << entry << " frame " << f << " joint " << j;
      const float* head = p1.Row(seq, "head", f);
      EXPECT_NEAR(head[0] * head[0] + head[3] * head[3] + head[6] * head[6], 1.0, 1e-5);
    }
  }
  // The description names the protocol set.
  EXPECT_NE(p1.header["description"].get<std::string>().find("set=amass-p1-train"),
            std::string::npos);
}

TEST_F(PrepareAmass, OneProtocolOnlyAndFourTrackers) {
  CommandResult r = RunTool(Prepare("--protocol amass-cross --trackers 4 -j 1"));
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("6 datasets written"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out_ / "amass-p1-train.apds"));
  const Apds d = ReadApds(out_ / "amass-cross-cmu-test.apds");
  EXPECT_EQ(d.header["num_trackers"], 4);
  EXPECT_EQ(d.header["feature_dim"], 72);
  r = RunTool(Prepare("--protocol amass-p1"));
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("8 listed files, 0 missing, 2 datasets written"), std::string::npos)
      << r.output;
  r = RunTool(Prepare("--protocol amass-p2"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("--protocol must be amass, amass-p1 or amass-cross, not 'amass-p2'"),
            std::string::npos)
      << r.error;
}

TEST_F(PrepareAmass, MissingRootFilesAndSubsetsAreErrorsThatSayWhichAndHowMany) {
  CommandResult r = RunTool("prepare --amass-root /nonexistent/amass --splits '" + splits_.path() +
                            "' --out-dir '" + out_.path() + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("AMASS root '/nonexistent/amass' is not a folder"), std::string::npos)
      << r.error;

  const std::string gone = "MPI_HDM05/dg/HDM_dg_05-02_01_120_poses.npz";
  fs::remove(root_ / gone);
  r = RunTool(Prepare());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("1 of 8 listed AMASS files are missing under '" + root_.path() +
                         "' (MPI_HDM05: 1 of 2); first missing: " + (root_ / gone)),
            std::string::npos)
      << r.error;
  EXPECT_NE(r.error.find("--allow-missing"), std::string::npos) << r.error;
  EXPECT_FALSE(fs::exists(out_ / "amass-p1-train.apds"));  // nothing written

  // --allow-missing: skipped where listed, counted in the summary.
  r = RunTool(Prepare("--allow-missing"));
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("8 listed files, 1 missing, 8 datasets written"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("amass-cross-hdm05-test.apds: 1 takes (MPI_HDM05 1), 121 frames, 0.00 "
                          "hours, 1 skipped"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(ReadApds(out_ / "amass-p1-test.apds").names.size(), 2u);

  // A whole subset folder missing: its count and the folder names looked for.
  fs::remove_all(root_ / "MPI_HDM05");
  r = RunTool(Prepare());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("2 of 8 listed AMASS files are missing under '" + root_.path() +
                         "' (MPI_HDM05: 2 of 2, no folder MPI_HDM05/ or HDM05/)"),
            std::string::npos)
      << r.error;
  // With --allow-missing the fold whose test set is empty is reported, not written.
  fs::remove(out_ / "amass-cross-hdm05-test.apds");
  r = RunTool(Prepare("--allow-missing"));
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("amass-cross-hdm05-test.apds: not written, no readable take"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out_ / "amass-cross-hdm05-test.apds"));
}

TEST_F(PrepareAmass, NewerAmassFolderNamesAreAccepted) {
  fs::rename(root_ / "BioMotionLab_NTroje", root_ / "BMLrub");
  fs::rename(root_ / "MPI_HDM05", root_ / "HDM05");
  const CommandResult r = RunTool(Prepare("--protocol amass-p1"));
  ASSERT_EQ(r.exit_code, 0) << r.error;
  // Sequences keep the split-list names.
  ExpectSet("amass-p1-test",
            Concat(Concat(Entries("CMU", "test"), Entries("BioMotionLab_NTroje", "test")),
                   Entries("MPI_HDM05", "test")));
}

TEST_F(PrepareAmass, BadFilesAreSkippedAndListed) {
  const std::string bad = "CMU/142/142_09_poses.npz";
  std::ofstream(root_ / bad) << "not a zip";
  const CommandResult r = RunTool(Prepare("--protocol amass-p1"));
  ASSERT_EQ(r.exit_code, 0) << r.error;
  EXPECT_NE(r.output.find("amass-p1-train.apds: 4 takes (BioMotionLab_NTroje 2, CMU 1, MPI_HDM05 "
                          "1), 358 frames, 0.00 hours, 1 skipped"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("  skipped " + (root_ / bad) + ": "), std::string::npos) << r.output;
}

TEST_F(PrepareAmass, OverlappingOrMissingListsAndUsageErrors) {
  // A test entry also in a train list.
  { std::ofstream(splits_ / "CMU/test_split.txt", std::ios::app) << "CMU/142/142_04_poses.npz\n"; }
  CommandResult r = RunTool(Prepare());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(
      r.error.find("'CMU/142/142_04_poses.npz' is listed in " + (splits_ / "CMU/train_split.txt") +
                   " and in " + (splits_ / "CMU/test_split.txt")),
      std::string::npos)
      << r.error;
  { std::ofstream(splits_ / "CMU/test_split.txt") << "CMU/142/142_19_poses.npz\n"; }
  ASSERT_EQ(RunTool(Prepare()).exit_code, 0);
  fs::remove(splits_ / "MPI_HDM05/test_split.txt");
  r = RunTool(Prepare());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find(splits_ / "MPI_HDM05/test_split.txt" + ": cannot open split list"),
            std::string::npos)
      << r.error;
  r = RunTool("prepare --amass-root '" + root_.path() + "' --splits /nonexistent --out-dir x");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("/nonexistent: not a folder (--splits"), std::string::npos) << r.error;
  // Usage: --splits and --out-dir are needed, --out and --root do not go with --amass-root.
  EXPECT_EQ(RunTool("prepare --amass-root '" + root_.path() + "' --out-dir x").exit_code, 2);
  EXPECT_EQ(RunTool("prepare --amass-root '" + root_.path() + "' --splits x").exit_code, 2);
  EXPECT_EQ(RunTool(Prepare("--out x.apds")).exit_code, 2);
  EXPECT_EQ(RunTool(Prepare("--root x")).exit_code, 2);
  EXPECT_EQ(RunTool("prepare --splits x --out y.apds a.npz").exit_code, 2);
  EXPECT_EQ(RunTool("prepare").exit_code, 2);
  r = RunTool("prepare --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("--amass-root"), std::string::npos);
}

// The real split lists: every entry counted per subset in the error for an empty AMASS root.
TEST(PrepareAmassRealLists, SizesOfTheRealSplitLists) {
  const std::string splits = std::string(AP_SOURCE_DIR) + "/../shared/data/splits/amass-protocol1";
  if (!fs::is_directory(splits)) GTEST_SKIP() << splits << " not found";
  test::TempDir root("ap_amass_empty"), tmp("ap_amass_tmp");
  // The entries used above are real ones.
  for (const auto& [subset, parts] : kLists)
    for (const auto& [part, entries] : parts) {
      const std::string list = ap::test::Slurp(splits + "/" + subset + "/" + part + "_split.txt");
      for (const std::string& e : entries) EXPECT_NE(list.find(e + "\n"), std::string::npos) << e;
    }
  const CommandResult r = RunTool("prepare --amass-root '" + root.path() + "' --splits '" + splits +
                                  "' --out-dir '" + (tmp / "out") + "'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("5356 of 5356 listed AMASS files are missing under '" + root.path() +
                         "' (BioMotionLab_NTroje: 3061 of 3061, no folder BioMotionLab_NTroje/ or "
                         "BMLrub/; CMU: 2080 of 2080, no folder CMU/; MPI_HDM05: 215 of 215, no "
                         "folder MPI_HDM05/ or HDM05/); first missing: " +
                         root.path() + "/CMU/142/142_04_poses.npz"),
            std::string::npos)
      << r.error;
}

// `avatarposer eval` on the generated AMASS-P1 test set with the shipped model: every test
// sequence scored, IK puts the hands on the controllers.
void ExpectEval(const test::TempDir& tmp, const std::string& model, const std::string& data,
                std::size_t sequences, std::size_t frames) {
  const CommandResult r = RunTool("eval --model '" + model + "' --data '" + data + "' --json '" +
                                  (tmp / "eval.json") + "' --per-sequence -j 1");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const json j = json::parse(ap::test::Slurp(tmp / "eval.json"));
  for (const char* pass : {"no_ik", "ik"}) {
    SCOPED_TRACE(pass);
    EXPECT_EQ(j[pass]["n_sequences"], sequences);
    EXPECT_EQ(j[pass]["n_frames"], frames);
    EXPECT_EQ(j[pass]["per_sequence"].size(), sequences);
    for (const char* m : {"mpjpe_cm", "mpjre_deg", "mpjve_cms", "hpe_cm"}) {
      const double v = j[pass][m].get<double>();
      EXPECT_TRUE(std::isfinite(v) && v >= 0) << m << " " << v;
    }
    EXPECT_GT(j[pass]["mpjpe_cm"].get<double>(), 0.0);
  }
  EXPECT_LT(j["ik"]["hpe_cm"].get<double>(), j["no_ik"]["hpe_cm"].get<double>());
}

TEST_F(PrepareAmass, EvalOfTheShippedModelOnTheGeneratedTestSet) {
  const std::string model = std::string(AP_SOURCE_DIR) + "/models/avatarposer.safetensors";
  if (!fs::exists(model)) GTEST_SKIP() << model << " not found";
  ASSERT_EQ(RunTool(Prepare("--protocol amass-p1")).exit_code, 0);
  const Apds test = ReadApds(out_ / "amass-p1-test.apds");
  EXPECT_EQ(test.names.size(), 3u);
  ExpectEval(tmp_, model, out_ / "amass-p1-test.apds", 3, 75 + 70 + 90);
  const json j = json::parse(ap::test::Slurp(tmp_ / "eval.json"));
  EXPECT_EQ(j["no_ik"]["per_sequence"][0]["name"], "CMU/142/142_19_poses.npz");
}

// A tiny training on a fold's training set (a few iterations, a small network), exported
// weights, eval on the fold's test set. Needs the trainer (libtorch).
TEST_F(PrepareAmass, TinyTrainingOnAFoldThenEval) {
  ASSERT_EQ(RunTool(Prepare("--protocol amass-cross")).exit_code, 0);
  const std::string run = tmp_ / "run";
  const std::string sets =
      " --set model.d_model=16 --set model.heads=2 --set model.layers=1 --set model.ff=32"
      " --set model.stabilizer_hidden=16 --set model.decoder_hidden=16 --set train.batch=8"
      " --set train.iterations=6 --set run.threads=1 --set run.device=cpu --set run.log_every=2"
      " --set run.checkpoint_every=6 --set run.progress=false --set run.out_dir='" +
      run + "' --set data.train='" + (out_ / "amass-cross-hdm05-train.apds") + "'";
  const CommandResult r = RunTool(
      "train --config '" + std::string(AP_SOURCE_DIR) + "/configs/avatarposer-paper.json'" + sets,
      TrainerBinary());
  if (r.exit_code != 0 && r.error.find("the trainer was not built") != std::string::npos)
    GTEST_SKIP() << "this build has no trainer (libtorch)";
  ASSERT_EQ(r.exit_code, 0) << r.error << r.output;
  EXPECT_NE(r.output.find("trained iterations 0 -> 6"), std::string::npos) << r.output;
  ASSERT_TRUE(fs::exists(run + "/model.safetensors"));
  const std::string log = ap::test::Slurp(run + "/log.csv");
  EXPECT_NE(log.find("\n6,"), std::string::npos) << log;
  // The fold's test set: both HDM05 takes (121 + 90 frames at 60 Hz).
  ExpectEval(tmp_, run + "/model.safetensors", out_ / "amass-cross-hdm05-test.apds", 2, 211);
}

}  // namespace
}  // namespace ap
