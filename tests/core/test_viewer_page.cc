// The viewer page: the compiled-in template (size, markers gone), the inline JSON parsed back
// (frames, parents, FK positions at 0.1 mm, ground truth resampled and cut, trackers = head and
// wrist poses), a hostile title escaped in HTML and JSON, the .glb page's base64, and errors
// (joint-count mismatch, short trackers, unwritable path) leaving an old file intact.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "io/gltf.h"
#include "viz/viewer_page.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

using nlohmann::json;

using test::Walk;

json PageData(const std::string& page) {
  const std::string open = "<script id=\"ap-data\" type=\"application/json\">";
  const std::size_t a = page.find(open);
  EXPECT_NE(a, std::string::npos);
  const std::size_t b = page.find("</script>", a);
  EXPECT_NE(b, std::string::npos);
  return json::parse(page.substr(a + open.size(), b - a - open.size()));
}

TEST(ViewerPage, TemplateIsCompiledInWithThreeJs) {
  const std::string& t = ViewerTemplate();
  EXPECT_GT(t.size(), 200u * 1024);  // three.js is in it
  EXPECT_LT(t.size(), 2u * 1024 * 1024);
  EXPECT_NE(t.find("AP_VIEWER_DATA"), std::string::npos);
  EXPECT_NE(t.find("<canvas id=\"view\">"), std::string::npos);
  EXPECT_EQ(t.find("<script src"), std::string::npos);  // nothing loaded from elsewhere
  EXPECT_EQ(t.find("src=\"http"), std::string::npos);
  EXPECT_EQ(t.find("href=\"http"), std::string::npos);
}

TEST(ViewerPage, InlineDataHoldsBothSkeletonsAndTrackers) {
  const Motion pred = Walk(40, 30.0, 0.0);
  const Motion gt = Walk(70, 60.0, 0.05);  // resampled to 30 Hz: 35 frames
  const std::vector<ViewerTracker> trackers = TrackersOfMotion(Walk(40, 30.0, 0.05));
  ViewerPageOptions o;
  o.title = "take </script><b>x</b> & \"q\"";
  const std::string page = FormatViewerPage(pred, &gt, trackers, o);
  EXPECT_EQ(page.find("AP_VIEWER_DATA"), std::string::npos);
  EXPECT_EQ(page.find("AP_VIEWER_TITLE"), std::string::npos);
  EXPECT_EQ(page.find("</script><b>"), std::string::npos);
  EXPECT_NE(
      page.find("<title>take &lt;/script&gt;&lt;b&gt;x&lt;/b&gt; &amp; &quot;q&quot;</title>"),
      std::string::npos);
  const json d = PageData(page);
  EXPECT_EQ(d["title"], o.title);
  EXPECT_EQ(d["frames"], 35);
  EXPECT_EQ(d["fps"], 30.0);
  EXPECT_EQ(d["parents"].get<std::vector<int>>(), Smpl22().parents);
  EXPECT_EQ(d["names"].get<std::vector<std::string>>(), Smpl22().names);
  ASSERT_EQ(d["pred"].size(), 35u * J * 3);
  ASSERT_EQ(d["gt"].size(), 35u * J * 3);
  const std::vector<Vec3> p = test::JointPositions(pred);
  for (std::size_t i : {0u, 7u, 22u * 20 + 15, 22u * 34 + 21})
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(d["pred"][3 * i + k].get<double>(), p[i][k], 5.1e-5);
  // Ground truth frame 10 (30 Hz) is source frame 20 (60 Hz).
  const std::vector<Vec3> g = test::JointPositions(gt);
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(d["gt"][3 * (10 * J + 20) + k].get<double>(), g[20 * J + 20][k], 1e-4);
  ASSERT_EQ(d["trackers"].size(), 3u);
  EXPECT_EQ(d["trackers"][0]["name"], "head");
  EXPECT_EQ(d["trackers"][2]["name"], "right_wrist");
  EXPECT_EQ(d["trackers"][1]["pos"].size(), 35u * 3);
  EXPECT_EQ(d["trackers"][1]["quat"].size(), 35u * 4);
  EXPECT_NEAR(d["trackers"][0]["pos"][3 * 5 + 1].get<double>(), trackers[0].positions[5].y(),
              5.1e-5);
  EXPECT_EQ(d["side_by_side"], true);
  EXPECT_EQ(d["error_full_red"], 0.1);
}

TEST(ViewerPage, PredictionAloneAndGlbPage) {
  const Motion pred = Walk(5, 30.0, 0.0);
  const json d = PageData(FormatViewerPage(pred, nullptr, {}, {}));
  EXPECT_TRUE(d["gt"].is_null());
  EXPECT_EQ(d["trackers"].size(), 0u);
  const std::string glb = FormatGlb(pred);
  const json g = PageData(FormatGltfViewerPage(glb));
  const std::string b64 = g["glb"];
  EXPECT_EQ(b64.size(), (glb.size() + 2) / 3 * 4);
  EXPECT_EQ(b64.substr(0, 8), "Z2xURgIA");  // "glTF" 2 0
  EXPECT_THROW(FormatGltfViewerPage("not a glb"), Error);
}

TEST(ViewerPage, ErrorsLeaveTheOldFile) {
  const test::TempDir dir("ap_test_viewer");
  const std::string path = dir / "v.html";
  { std::ofstream(path) << "old"; }
  const Motion pred = Walk(10, 30.0, 0.0);
  Motion gt = pred;
  gt.skeleton.names.pop_back();
  gt.skeleton.parents.pop_back();
  gt.skeleton.offsets.pop_back();
  gt.rotations.resize(10 * 21);
  gt.translations.resize(10 * 21);
  EXPECT_THROW(WriteViewerPage(path, pred, &gt, {}, "t"), Error);
  std::vector<ViewerTracker> short_trackers = TrackersOfMotion(Walk(4, 30.0, 0.0));
  EXPECT_THROW(WriteViewerPage(path, pred, nullptr, short_trackers, "t"), Error);
  Motion bad = pred;
  bad.translations[3].y() = NAN;
  EXPECT_THROW(WriteViewerPage(path, bad, nullptr, {}, "t"), Error);
  EXPECT_THROW(WriteViewerPage("/nonexistent-dir/v.html", pred, nullptr, {}, "t"), Error);
  EXPECT_EQ(test::Slurp(path), "old");
}

}  // namespace
}  // namespace ap
