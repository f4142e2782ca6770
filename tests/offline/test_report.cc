// The results report on small hand-made eval files: tables with the right numbers and best
// values, the orderings, budgets and commands, the PNG plots, and a clear error for each kind
// of bad input.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "offline/report.h"
#include "viz/render.h"

namespace ap {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

void Write(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

// The scalar metrics of a pass or a take of `frames` frames with MPJPE `mpjpe`, H-PE `hpe` and
// L-PE `lpe`: MPJRE, MPJVE and Jitter follow MPJPE, foot skating and floor penetration follow
// L-PE, the other metrics are the same everywhere.
json Metrics(double mpjpe, double hpe, double lpe, int frames) {
  return {{"mpjre_deg", mpjpe + 1},
          {"mpjre_geodesic_deg", 6.0},
          {"mpjpe_cm", mpjpe},
          {"mpjve_cms", 2 * mpjpe},
          {"jitter", 2.5 + mpjpe / 10},
          {"jitter_gt", 2.5},
          {"hpe_cm", hpe},
          {"upe_cm", 4.0},
          {"lpe_cm", lpe},
          {"rootpe_cm", 8.0},
          {"foot_skate_cms", 3 * lpe},
          {"floor_penetration_cm", lpe / 4},
          {"floor_penetration_gt_cm", 0.1},
          {"n_frames", frames}};
}

// One pass of an eval JSON with MPJPE `mpjpe` and H-PE `hpe` (L-PE 7 cm) on two takes of one
// source, take1 and take2, of 50 frames each and with the same metrics.
json Pass(double mpjpe, double hpe, const std::string& ik, bool trace) {
  json j = Metrics(mpjpe, hpe, 7.0, 100);
  j["n_sequences"] = 2;
  j["ik"] = ik;
  for (const std::string take : {"take1", "take2"}) {
    json t = Metrics(mpjpe, hpe, 7.0, 50);
    t["name"] = take;
    j["per_sequence"].push_back(t);
  }
  std::vector<double> joints(smpl::kNumJoints, mpjpe);
  joints[20] = joints[21] = hpe;
  j["per_joint_mpjpe_cm"] = joints;
  if (trace) {
    std::vector<double> e(50), h(50);
    for (int f = 0; f < 50; ++f) {
      e[f] = mpjpe + 0.05 * f;
      h[f] = hpe + 0.1 * f;
    }
    j["trace"] = {{"name", "take1"}, {"fps", 60.0}, {"mpjpe_cm", e}, {"hpe_cm", h}};
  }
  return j;
}

json Methods() {
  return {{"methods",
           {{{"name", "ours"},
             {"label", "AvatarPoser"},
             {"kind", "ours"},
             {"budget", "400 iterations"},
             {"train", "avatarposer train --config a.json"},
             {"model", "models/table/ours.safetensors"},
             {"eval", "avatarposer eval --model models/table/ours.safetensors"}},
            {{"name", "gru"},
             {"label", "GRU"},
             {"kind", "baseline"},
             {"budget", "400 iterations"},
             {"train", "avatarposer train --config g.json"},
             {"model", "models/table/gru.safetensors"}},
            {{"name", "nostab"},
             {"label", "No Stabilizer"},
             {"kind", "ablation"},
             {"budget", "400 iterations"},
             {"train", ""},
             {"model", ""},
             {"of", "ours"},
             {"claim", "the Stabilizer helps"}}}}};
}

// The methods plus a four-input method "four" (listed, never ranked).
json WithFourInputs(json methods) {
  methods["methods"].push_back({{"name", "four"},
                                {"label", "Four inputs"},
                                {"kind", "ours"},
                                {"budget", ""},
                                {"train", ""},
                                {"model", ""},
                                {"inputs", 4}});
  return methods;
}

// A results folder: P1 and P2, ours with both passes (IK halves the hand error), a GRU
// baseline that is worse on P1 and better on P2, an ablation that is worse.
fs::path MakeResults(const std::string& name) {
  const fs::path dir = fs::path(test::ScratchDir().path()) / name;
  fs::remove_all(dir);
  Write(dir / "methods.json", Methods().dump());
  for (const std::string p : {"p1", "p2"}) {
    const double gru = p == "p1" ? 6.0 : 3.0;
    Write(dir / p / "ours.json", json{{"model", "m"},
                                      {"data", "data/prepared/" + p + ".apds"},
                                      {"no_ik", Pass(4.0, 10.0, "off", true)},
                                      {"ik", Pass(3.5, 1.25, "analytic", true)}}
                                     .dump());
    Write(dir / p / "gru.json", json{{"ik", Pass(gru, 2.0, "analytic", true)}}.dump());
    Write(dir / p / "nostab.json", json{{"ik", Pass(5.0, 2.0, "analytic", false)}}.dump());
  }
  return dir;
}

TEST(Report, TablesOrderingsBudgetsAndPlots) {
  const fs::path dir = MakeResults("report-ok");
  const fs::path out = dir / "page" / "results.md";
  ReportOptions o;
  o.results_dir = dir.string();
  o.out = out.string();
  o.command = "scripts/results.sh";
  const auto written = WriteReport(o);
  ASSERT_EQ(written.size(), 5u);  // 2 protocols x (joints, trace) + the page
  const std::string md = ap::test::Slurp(out);
  EXPECT_NE(md.find("Made by one command: `scripts/results.sh`"), std::string::npos);
  EXPECT_NE(md.find("## P1: "), std::string::npos);
  EXPECT_NE(md.find("## P2: "), std::string::npos);
  EXPECT_EQ(md.find("## AMASS-P1"), std::string::npos);
  EXPECT_NE(md.find("2 test takes, 100 frames, `data/prepared/p1.apds`"), std::string::npos);
  EXPECT_EQ(md.find("Per source"), std::string::npos);  // the takes are of one source
  // Rows: ours with IK then without, GRU, the ablation; best MPJPE (3.50 on P1) and H-PE bold.
  const std::string row_ik =
      "| AvatarPoser | ours | analytic | **4.50** | **3.50** | **7.00** | **2.85** | **1.25** |";
  const std::string row_off = "| AvatarPoser | ours | off | 5.00 | 4.00 | 8.00 | 2.90 | 10.00 |";
  ASSERT_NE(md.find(row_ik), std::string::npos) << md;
  ASSERT_NE(md.find(row_off), std::string::npos) << md;
  EXPECT_LT(md.find(row_ik), md.find(row_off));
  EXPECT_NE(md.find("| GRU | baseline | analytic | 7.00 | 6.00 |"), std::string::npos);
  // A method with more inputs is listed but never bold, even where it is lowest.
  {
    const fs::path dir4 = MakeResults("report-four");
    json m = WithFourInputs(Methods());
    Write(dir4 / "methods.json", m.dump());
    for (const std::string p : {"p1", "p2"})
      Write(dir4 / p / "four.json", json{{"ik", Pass(1.0, 0.5, "analytic", true)}}.dump());
    ReportOptions o4 = o;  // the page outside the results folder (a folder there is a protocol)
    o4.results_dir = dir4.string();
    const fs::path out4 = dir4.parent_path() / "report-four-page" / "results.md";
    fs::create_directories(out4.parent_path());
    o4.out = out4.string();
    WriteReport(o4);
    const std::string md4 = ap::test::Slurp(out4);
    EXPECT_NE(md4.find("| Four inputs | ours | analytic | 2.00 | 1.00 |"), std::string::npos)
        << md4;
    EXPECT_NE(md4.find(row_ik), std::string::npos) << md4;  // still the best of the rest
    m["methods"].back()["inputs"] = 5;
    Write(dir4 / "methods.json", m.dump());
    EXPECT_THROW(WriteReport(o4), Error);
  }
  // On P2 the GRU is best: its MPJPE is bold there.
  const std::string p2 = md.substr(md.find("## P2: "));
  EXPECT_NE(p2.find("| GRU | baseline | analytic | **4.00** | **3.00** |"), std::string::npos);
  EXPECT_NE(md.find("Ground truth's jitter: 2.50; its floor penetration: 0.10 cm."),
            std::string::npos);
  // The orderings: they hold on P1, the MPJPE one does not on P2.
  const std::string p1 = md.substr(0, md.find("## P2: "));
  EXPECT_NE(p1.find("AvatarPoser has a lower MPJPE than every baseline: **holds** (3.50 cm; "
                    "best baseline: GRU, 6.00 cm)"),
            std::string::npos);
  EXPECT_NE(p2.find("AvatarPoser has a lower MPJPE than every baseline: **does not hold**"),
            std::string::npos);
  EXPECT_NE(p1.find("IK cuts the hand error of AvatarPoser: **holds** (H-PE 10.00 cm without "
                    "IK, 1.25 cm with"),
            std::string::npos);
  EXPECT_NE(p1.find("The Stabilizer helps: **holds** (MPJPE 3.50 cm for AvatarPoser, 5.00 cm "
                    "for No Stabilizer"),
            std::string::npos);
  // Plots embedded relative to the page, and budgets and commands.
  EXPECT_NE(md.find("](images/results-p1-joints.png)"), std::string::npos);
  EXPECT_NE(md.find("](images/results-p2-trace.png)"), std::string::npos);
  EXPECT_NE(md.find("| AvatarPoser | ours | 400 iterations | `models/table/ours.safetensors` |"),
            std::string::npos);
  EXPECT_NE(md.find("| No Stabilizer | ablation | 400 iterations | none |"), std::string::npos);
  EXPECT_NE(md.find("# GRU\navatarposer train --config g.json\n"), std::string::npos);
  EXPECT_NE(md.find("avatarposer eval --model models/table/ours.safetensors"), std::string::npos);
  // The PNGs: bars of the two main methods, the trace of both, stacked MPJPE and H-PE charts.
  const Image bars = ReadPng((out.parent_path() / "images" / "results-p1-joints.png").string());
  EXPECT_EQ(bars.width, 1400);
  EXPECT_EQ(bars.height, 520);
  const Image trace = ReadPng((out.parent_path() / "images" / "results-p1-trace.png").string());
  EXPECT_EQ(trace.height, 840);
  int first_colour = 0, second_colour = 0;
  for (int y = 0; y < bars.height; ++y)
    for (int x = 0; x < bars.width; ++x) {
      first_colour += bars.At(x, y) == PaletteColor(0);
      second_colour += bars.At(x, y) == PaletteColor(1);
    }
  // GRU's bars (6 cm, 2 cm hands) cover more than ours (3.5 cm, 1.25 cm hands).
  EXPECT_GT(first_colour, 1000);
  EXPECT_GT(second_colour, first_colour);
}

struct Take {
  std::string name;
  int frames;
  double mpjpe, lpe;
};
// A pass over `takes` (H-PE 1 cm) whose mean MPJPE and L-PE are `mpjpe` and `lpe`, worked out by
// hand (each take counts once).
json TakesPass(const std::vector<Take>& takes, double mpjpe, double lpe, const std::string& ik) {
  int frames = 0;
  for (const Take& t : takes) frames += t.frames;
  json j = Metrics(mpjpe, 1.0, lpe, frames);
  j["n_sequences"] = takes.size();
  j["ik"] = ik;
  for (const Take& t : takes) {
    json e = Metrics(t.mpjpe, 1.0, t.lpe, t.frames);
    e["name"] = t.name;
    j["per_sequence"].push_back(e);
  }
  return j;
}

TEST(Report, TakeSourceIsTheFirstFolder) {
  EXPECT_EQ(TakeSource("salsa/01.bvh"), "salsa");
  EXPECT_EQ(TakeSource("dataset-2/sub/dataset-2_walk_001.bvh"), "dataset-2");
  EXPECT_EQ(TakeSource("take1"), "");
}

// P2 with two sources, salsa (2 takes of 100 and 300 frames) and martial (1 take): a table per
// source after the main one, each source's numbers the mean over its takes (not over frames),
// the best of each column bold among the three-tracker methods.
TEST(Report, PerSourceTables) {
  const fs::path dir = fs::path(test::ScratchDir().path()) / "report-sources";
  fs::remove_all(dir);
  const json methods = WithFourInputs(Methods());
  Write(dir / "methods.json", methods.dump());
  // MPJPE and L-PE of salsa/01, salsa/02 and martial/01, and their means over the three takes.
  const auto pass = [](const std::array<double, 3>& mpjpe, const std::array<double, 3>& lpe,
                       double mean_mpjpe, double mean_lpe, const std::string& ik) {
    return TakesPass({{"martial/01.bvh", 200, mpjpe[2], lpe[2]},
                      {"salsa/01.bvh", 100, mpjpe[0], lpe[0]},
                      {"salsa/02.bvh", 300, mpjpe[1], lpe[1]}},
                     mean_mpjpe, mean_lpe, ik);
  };
  Write(dir / "p2" / "ours.json", json{{"ik", pass({2, 4, 9}, {4, 8, 12}, 5, 8, "analytic")},
                                       {"no_ik", pass({3, 5, 10}, {4, 8, 12}, 6, 8, "off")}}
                                      .dump());
  Write(dir / "p2" / "gru.json",
        json{{"ik", pass({6, 10, 5}, {2, 6, 16}, 7, 8, "analytic")}}.dump());
  Write(dir / "p2" / "nostab.json",
        json{{"ik", pass({8, 8, 11}, {10, 10, 10}, 9, 10, "analytic")}}.dump());
  Write(dir / "p2" / "four.json",
        json{{"ik", pass({1, 1, 1}, {1, 1, 1}, 1, 1, "analytic")}}.dump());
  const fs::path out = dir.parent_path() / "report-sources-page" / "results.md";
  fs::create_directories(out.parent_path());
  ReportOptions o;
  o.results_dir = dir.string();
  o.out = out.string();
  WriteReport(o);
  const std::string md = ap::test::Slurp(out);
  const auto caption = md.find(
      "Per source (the first folder of the take names), each averaged over its own takes: "
      "`martial`, 1 take, 200 frames (ground truth's floor penetration 0.10 cm); `salsa`, 2 "
      "takes, 400 frames (ground truth's floor penetration 0.10 cm).\n\n"
      "| Method | Kind | IK | martial MPJPE (cm) | salsa MPJPE (cm) | martial MPJVE (cm/s) | "
      "salsa MPJVE (cm/s) | martial L-PE (cm) | salsa L-PE (cm) | martial Foot skating (cm/s) | "
      "salsa Foot skating (cm/s) | martial Floor penetration (cm) | salsa Floor penetration (cm) "
      "|\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  ASSERT_NE(caption, std::string::npos) << md;
  EXPECT_GT(caption,
            md.find("| AvatarPoser | ours | analytic | **6.00** | **5.00** |"));  // main table
  EXPECT_LT(caption, md.find("The paper's orderings"));
  const std::string table = md.substr(caption);
  // Salsa's MPJPE of ours with IK: (2 + 4) / 2 = 3 (over frames it would be 3.5).
  for (const std::string row :
       {"| AvatarPoser | ours | analytic | 9.00 | **3.00** | 18.00 | **6.00** | 12.00 | 6.00 | "
        "36.00 | 18.00 | 3.00 | 1.50 |\n",
        "| AvatarPoser | ours | off | 10.00 | 4.00 | 20.00 | 8.00 | 12.00 | 6.00 | 36.00 | 18.00 "
        "| 3.00 | 1.50 |\n",
        "| GRU | baseline | analytic | **5.00** | 8.00 | **10.00** | 16.00 | 16.00 | **4.00** | "
        "48.00 | **12.00** | 4.00 | **1.00** |\n",
        "| No Stabilizer | ablation | analytic | 11.00 | 8.00 | 22.00 | 16.00 | **10.00** | 10.00 "
        "| **30.00** | 30.00 | **2.50** | 2.50 |\n",
        // Lowest everywhere, but it reads four trackers: not ranked.
        "| Four inputs | ours | analytic | 1.00 | 1.00 | 2.00 | 2.00 | 1.00 | 1.00 | 3.00 | 3.00 | "
        "0.25 | 0.25 |\n"})
    EXPECT_NE(table.find(row), std::string::npos) << row << "\n" << table;
}

// One source: its mean is the pass's mean in every metric (the rule of the main table: each
// take counts once, whatever its length), and the page has no per-source table.
TEST(Report, OneSourceMeansAreThePassMeans) {
  const fs::path dir = fs::path(test::ScratchDir().path()) / "report-one-source";
  fs::remove_all(dir);
  Write(dir / "methods.json", Methods().dump());
  // MPJPE (2 + 6) / 2 = 4 and L-PE (4 + 8) / 2 = 6 (over frames: 5 and 7).
  const json pass =
      TakesPass({{"salsa/01.bvh", 100, 2, 4}, {"salsa/02.bvh", 300, 6, 8}}, 4, 6, "analytic");
  for (const std::string m : {"ours", "gru", "nostab"})
    Write(dir / "p1" / (m + ".json"), json{{"ik", pass}}.dump());
  const ReportData d = LoadReportData(dir.string());
  const ReportPass& p = *d.protocols.at(0).entries.at(0).ik;
  const std::vector<ReportSource> sources = SourceMeans(p.takes);
  ASSERT_EQ(sources.size(), 1u);
  EXPECT_EQ(sources[0].name, "salsa");
  EXPECT_EQ(sources[0].takes, 2u);
  EXPECT_EQ(sources[0].mean.frames, p.mean.frames);
  for (double SequenceMetrics::*m :
       {&SequenceMetrics::mpjre_deg, &SequenceMetrics::mpjre_geodesic_deg,
        &SequenceMetrics::mpjpe_cm, &SequenceMetrics::mpjve_cms, &SequenceMetrics::jitter,
        &SequenceMetrics::jitter_gt, &SequenceMetrics::hpe_cm, &SequenceMetrics::upe_cm,
        &SequenceMetrics::lpe_cm, &SequenceMetrics::rootpe_cm, &SequenceMetrics::foot_skate_cms,
        &SequenceMetrics::floor_penetration_cm, &SequenceMetrics::floor_penetration_gt_cm})
    EXPECT_DOUBLE_EQ(sources[0].mean.*m, p.mean.*m);
  EXPECT_DOUBLE_EQ(sources[0].mean.mpjpe_cm, 4.0);
  EXPECT_DOUBLE_EQ(sources[0].mean.lpe_cm, 6.0);
  const std::string md = ReportMarkdown(d, {}, "images", "scripts/results.sh");
  EXPECT_NE(md.find("| AvatarPoser | ours | analytic | **5.00** | **4.00** | **8.00** |"),
            std::string::npos)
      << md;
  EXPECT_EQ(md.find("Per source"), std::string::npos) << md;
}

std::string ErrorOf(const fs::path& dir) {
  try {
    LoadReportData(dir.string());
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

bool Has(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

TEST(Report, BadInputGivesClearErrors) {
  const fs::path base = fs::path(test::ScratchDir().path());
  EXPECT_TRUE(Has(ErrorOf(base / "report-none"), "no such results folder"));

  fs::path dir = MakeResults("report-no-methods");
  fs::remove(dir / "methods.json");
  EXPECT_TRUE(Has(ErrorOf(dir), "methods.json: missing")) << ErrorOf(dir);

  dir = MakeResults("report-missing-file");
  fs::remove(dir / "p2" / "gru.json");
  std::string e = ErrorOf(dir);
  EXPECT_TRUE(Has(e, "p2/gru.json: missing (no p2 results of method 'gru'")) << e;

  dir = MakeResults("report-no-key");
  json j = json::parse(ap::test::Slurp(dir / "p1" / "ours.json"));
  j["ik"].erase("mpjve_cms");
  Write(dir / "p1" / "ours.json", j.dump());
  e = ErrorOf(dir);
  EXPECT_TRUE(Has(e, "p1/ours.json: ik: no 'mpjve_cms'")) << e;

  dir = MakeResults("report-no-pass");
  Write(dir / "p1" / "gru.json", "{\"model\": \"x\"}");
  EXPECT_TRUE(Has(ErrorOf(dir), "neither 'ik' nor 'no_ik'")) << ErrorOf(dir);

  dir = MakeResults("report-bad-json");
  Write(dir / "p1" / "gru.json", "{\"ik\": ");
  EXPECT_TRUE(Has(ErrorOf(dir), "p1/gru.json: bad JSON")) << ErrorOf(dir);

  dir = MakeResults("report-unknown-protocol");
  fs::create_directories(dir / "p3");
  e = ErrorOf(dir);
  EXPECT_TRUE(Has(e, "unknown protocol 'p3' (known: p1, p2, amass-p1)")) << e;

  dir = MakeResults("report-no-protocol");
  fs::remove_all(dir / "p1");
  fs::remove_all(dir / "p2");
  EXPECT_TRUE(Has(ErrorOf(dir), "no protocol folder")) << ErrorOf(dir);

  // per_sequence: missing, a malformed entry (named by index and take), takes that do not add up.
  const auto gru_error = [&](const std::string& name, const std::function<void(json&)>& edit) {
    const fs::path d = MakeResults(name);
    json g = json::parse(ap::test::Slurp(d / "p2" / "gru.json"));
    edit(g["ik"]);
    Write(d / "p2" / "gru.json", g.dump());
    return ErrorOf(d);
  };
  e = gru_error("report-no-per-sequence", [](json& p) { p.erase("per_sequence"); });
  EXPECT_TRUE(Has(e, "p2/gru.json: ik: no 'per_sequence' (an array of each take's metrics")) << e;
  e = gru_error("report-take-no-key", [](json& p) { p["per_sequence"][1].erase("lpe_cm"); });
  EXPECT_TRUE(Has(e, "p2/gru.json: ik: per_sequence[1] (take2): no 'lpe_cm'")) << e;
  e = gru_error("report-take-no-name", [](json& p) { p["per_sequence"][0].erase("name"); });
  EXPECT_TRUE(Has(e, "p2/gru.json: ik: per_sequence[0]: no 'name'")) << e;
  e = gru_error("report-take-number", [](json& p) { p["per_sequence"][0] = 3; });
  EXPECT_TRUE(Has(e, "p2/gru.json: ik: per_sequence[0]: not a JSON object of metrics")) << e;
  e = gru_error("report-take-missing", [](json& p) { p["per_sequence"].erase(1); });
  EXPECT_TRUE(Has(e,
                  "p2/gru.json: ik: 'per_sequence' holds 1 takes of 50 frames, but "
                  "'n_sequences' and 'n_frames' are 2 and 100"))
      << e;

  // Results of one protocol on other takes, or on more of them.
  e = gru_error("report-other-takes", [](json& p) { p["per_sequence"][1]["name"] = "take3"; });
  EXPECT_TRUE(Has(e, "p2/gru.json: per_sequence[1] is take3 (50 frames), but ")) << e;
  EXPECT_TRUE(Has(e, "p2/ours.json has take2 (50 frames): not the same test set")) << e;
  e = gru_error("report-other-test-set", [](json& p) {
    p["per_sequence"].push_back(p["per_sequence"][0]);
    p["n_sequences"] = 3;
    p["n_frames"] = 150;
  });
  EXPECT_TRUE(Has(e, "p2/gru.json: 3 sequences, 150 frames, but")) << e;
  EXPECT_TRUE(Has(e, "not the same test set")) << e;

  dir = MakeResults("report-bad-kind");
  j = Methods();
  j["methods"][1]["kind"] = "rival";
  Write(dir / "methods.json", j.dump());
  EXPECT_TRUE(Has(ErrorOf(dir), "kind 'rival' is not ours, baseline or ablation"));
  j = Methods();
  j["methods"][2].erase("budget");
  Write(dir / "methods.json", j.dump());
  EXPECT_TRUE(Has(ErrorOf(dir), "methods.json: methods[2]: no 'budget'")) << ErrorOf(dir);
  j = Methods();
  j["methods"][2]["of"] = "nobody";
  Write(dir / "methods.json", j.dump());
  EXPECT_TRUE(Has(ErrorOf(dir), "'nostab' is of 'nobody', which is not listed"));

  ReportOptions o;
  o.results_dir = MakeResults("report-no-out").string();
  EXPECT_THROW(WriteReport(o), Error);
}

TEST(Report, NotesBecomeTheDiscussion) {
  const fs::path dir = MakeResults("report-notes");
  const fs::path out = fs::path(test::ScratchDir().path()) / "report-notes-page";
  fs::create_directories(out);
  const fs::path notes = out / "notes.md", page = out / "page.md";
  Write(notes, "Why KNN wins P1: the split shares actors.\n");
  ReportOptions o;
  o.results_dir = dir.string();
  o.out = page.string();
  o.notes = notes.string();
  WriteReport(o);
  const std::string s = ap::test::Slurp(page);
  const auto d = s.find("## Discussion\n\nWhy KNN wins P1: the split shares actors.\n");
  ASSERT_NE(d, std::string::npos) << s;
  EXPECT_LT(d, s.find("## Budgets, commands and model files"));
  o.notes = (out / "missing.md").string();
  try {
    WriteReport(o);
    ADD_FAILURE() << "no error for a missing notes file";
  } catch (const Error& e) {
    EXPECT_TRUE(Has(e.what(), "missing.md: cannot open the notes file")) << e.what();
  }
}

}  // namespace
}  // namespace ap
