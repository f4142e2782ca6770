// Pose renderer: the views project the SMPL-22 rest pose the documented way round (head up, the
// body's left on the right of the FRONT view, its front to the left of the SIDE view), the
// grid lies at the feet, left/right tints differ, filmstrip layout, PNG round trip and atomic,
// failing writes.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/motion.h"
#include "core/skeleton.h"
#include "viz/render.h"

namespace ap {
namespace {

namespace fs = std::filesystem;

constexpr Rgb kHead{255, 0, 255}, kPelvis{0, 255, 255}, kLWrist{255, 0, 0}, kRWrist{0, 200, 0},
    kLFoot{255, 128, 0}, kLAnkle{128, 0, 255}, kLShoulder{255, 255, 0}, kLElbow{120, 60, 0},
    kRShoulder{0, 90, 90}, kRElbow{90, 0, 40}, kSpine3{200, 0, 120}, kNeck{0, 120, 200};

RenderSkeleton MarkedRest() {
  RenderSkeleton s = RenderSkeletonFromRest(Smpl22(), Rgb{40, 100, 200});
  s.joint_colors.assign(smpl::kNumJoints, Rgb{60, 60, 60});
  s.joint_colors[smpl::kHead] = kHead;
  s.joint_colors[smpl::kPelvis] = kPelvis;
  s.joint_colors[smpl::kLeftWrist] = kLWrist;
  s.joint_colors[smpl::kRightWrist] = kRWrist;
  s.joint_colors[smpl::kLeftFoot] = kLFoot;
  s.joint_colors[smpl::kLeftAnkle] = kLAnkle;
  s.joint_colors[smpl::kLeftShoulder] = kLShoulder;
  s.joint_colors[smpl::kLeftElbow] = kLElbow;
  s.joint_colors[smpl::kRightShoulder] = kRShoulder;
  s.joint_colors[smpl::kRightElbow] = kRElbow;
  s.joint_colors[smpl::kSpine3] = kSpine3;
  s.joint_colors[smpl::kNeck] = kNeck;
  return s;
}

RenderOptions ThreeViews() {
  RenderOptions o;
  o.views = {View::kFront, View::kSide, View::kTop};
  o.elevation_deg = 0;  // exact elevations: the ground plane is one row
  return o;
}

struct Spot {
  double x = 0, y = 0;
  int count = 0;
};

// Centroid of the pixels of exactly colour c inside view k (columns k*w .. (k+1)*w).
Spot Find(const Image& img, int k, int w, Rgb c) {
  Spot s;
  for (int y = 0; y < img.height; ++y)
    for (int x = k * w; x < (k + 1) * w; ++x)
      if (img.At(x, y) == c) {
        s.x += x;
        s.y += y;
        ++s.count;
      }
  if (s.count) {
    s.x /= s.count;
    s.y /= s.count;
  }
  return s;
}

double Luma(Rgb c) { return 0.299 * c.r + 0.587 * c.g + 0.114 * c.b; }

TEST(Render, ImageSizeFollowsViewsAndRows) {
  RenderOptions o = ThreeViews();
  o.view_width = 300;
  o.view_height = 250;
  const Image img = RenderPose({MarkedRest()}, o);
  const int band = 7 * o.text_scale + 14;  // caption band above the views
  EXPECT_EQ(img.width, 900);
  EXPECT_EQ(img.height, 250 + band);
  EXPECT_EQ(img.pixels.size(), static_cast<std::size_t>(900 * (250 + band) * 3));
  const Image strip = RenderFilmstrip({{MarkedRest()}, {MarkedRest()}, {MarkedRest()}}, o,
                                      {"FRAME 0", "FRAME 1", "FRAME 2"});
  EXPECT_EQ(strip.width, 900);
  EXPECT_EQ(strip.height, 3 * 250 + band);
}

TEST(Render, FrontViewHeadUpLeftWristOnImageRight) {
  const RenderOptions o = ThreeViews();
  const Image img = RenderPose({MarkedRest()}, o);
  const int w = o.view_width;
  const Spot head = Find(img, 0, w, kHead), pelvis = Find(img, 0, w, kPelvis);
  const Spot lw = Find(img, 0, w, kLWrist), rw = Find(img, 0, w, kRWrist);
  ASSERT_GT(head.count, 10);
  ASSERT_GT(pelvis.count, 10);
  ASSERT_GT(lw.count, 10);
  ASSERT_GT(rw.count, 10);
  // Head 0.576 m above the pelvis: well above it in the image (rows grow downwards).
  EXPECT_LT(head.y, pelvis.y - 50);
  // The body's left (+X) on the image's right, as documented in render.h.
  EXPECT_GT(lw.x, pelvis.x + 80);
  EXPECT_LT(rw.x, pelvis.x - 80);
  // Arms straight out: wrists at about the same height, symmetric about the pelvis.
  EXPECT_NEAR(lw.y, rw.y, 2.0);
  EXPECT_NEAR(lw.x - pelvis.x, pelvis.x - rw.x, 3.0);
  // Same scale for both axes: pixel distance ratio matches the metric ratio.
  const double dx_m = 0.681284 - (-0.684196), dy_m = 0.352572 - (-0.223333);
  EXPECT_NEAR((lw.x - rw.x) / (pelvis.y - head.y), dx_m / dy_m, 0.05);
}

TEST(Render, SideViewFacesLeftTopViewFrontDown) {
  const RenderOptions o = ThreeViews();
  const Image img = RenderPose({MarkedRest()}, o);
  const int w = o.view_width;
  // SIDE: head above the pelvis; the left foot (toes, z = +0.09) is in front of the left ankle
  // (z = -0.03), and the front (+Z) points to the image's left.
  const Spot head = Find(img, 1, w, kHead), pelvis = Find(img, 1, w, kPelvis);
  const Spot foot = Find(img, 1, w, kLFoot), ankle = Find(img, 1, w, kLAnkle);
  ASSERT_GT(head.count, 5);
  ASSERT_GT(foot.count, 5);
  ASSERT_GT(ankle.count, 5);
  EXPECT_LT(head.y, pelvis.y - 50);
  EXPECT_LT(foot.x, ankle.x - 15);
  // TOP: +X right, +Z (the front) down.
  const Spot lw = Find(img, 2, w, kLWrist), rw = Find(img, 2, w, kRWrist);
  const Spot tfoot = Find(img, 2, w, kLFoot), tankle = Find(img, 2, w, kLAnkle);
  ASSERT_GT(lw.count, 5);
  ASSERT_GT(rw.count, 5);
  EXPECT_GT(lw.x, rw.x + 200);
  if (tfoot.count > 3 && tankle.count > 3) {
    EXPECT_GT(tfoot.y, tankle.y + 15);
  }
  // The same scale in every view: the head-to-left-foot height in FRONT equals that in SIDE.
  const Spot fhead = Find(img, 0, w, kHead), ffoot = Find(img, 0, w, kLFoot);
  EXPECT_NEAR(ffoot.y - fhead.y, foot.y - head.y, 2.0);
}

// Darkest row of one image column between rows y0 and y1 (the grid line, far from the body).
int DarkestRow(const Image& img, int x, int y0, int y1) {
  int best = -1;
  double best_luma = 1e9;
  for (int y = y0; y < y1; ++y) {
    const double l = Luma(img.At(x, y));
    if (l < best_luma) {
      best_luma = l;
      best = y;
    }
  }
  return best;
}

TEST(Render, GroundGridAtFeetLevel) {
  RenderOptions o = ThreeViews();
  const Image img = RenderPose({MarkedRest()}, o);
  const int band = 7 * o.text_scale + 14, label = 7 * o.text_scale + 10;
  const Spot foot = Find(img, 0, o.view_width, kLFoot);
  const Spot head = Find(img, 0, o.view_width, kHead);
  ASSERT_GT(foot.count, 5);
  // Column 6 of the FRONT view is far from the body (wrists are ~0.68 m out, the grid spans
  // +-1.5 m): the only thing drawn there is the ground line.
  const int y0 = band + label + 2, y1 = img.height - 2;
  const int row = DarkestRow(img, 6, y0, y1);
  EXPECT_LT(Luma(img.At(6, row)), Luma(o.background) - 20);
  // The rest pose's lowest joint is the left foot (y = -1.1437): the grid is there.
  EXPECT_NEAR(row, foot.y, 1.5);
  // Nothing else in that column: away from the grid row it is background.
  for (int y = y0; y < y1; ++y)
    if (std::abs(y - row) > 2) {
      EXPECT_EQ(img.At(6, y), o.background) << "row " << y;
    }

  // An explicit ground at y = 0 puts the grid between the pelvis (-0.22) and the head (0.35).
  o.ground_y = 0.0;
  const Image img0 = RenderPose({MarkedRest()}, o);
  const Spot head0 = Find(img0, 0, o.view_width, kHead),
             pelvis0 = Find(img0, 0, o.view_width, kPelvis);
  const int row0 = DarkestRow(img0, 6, y0, y1);
  EXPECT_GT(row0, head0.y + 5);
  EXPECT_LT(row0, pelvis0.y - 5);
  (void)head;
}

TEST(Render, LeftBonesLighterThanRightMirrorShows) {
  const RenderOptions o = ThreeViews();
  RenderSkeleton s = MarkedRest();
  const Image img = RenderPose({s}, o);
  const int w = o.view_width;
  auto mid = [&](const Image& im, Rgb a, Rgb b) {
    const Spot p = Find(im, 0, w, a), q = Find(im, 0, w, b);
    EXPECT_GT(p.count, 5);
    EXPECT_GT(q.count, 5);
    return im.At(static_cast<int>(std::lround(0.5 * (p.x + q.x))),
                 static_cast<int>(std::lround(0.5 * (p.y + q.y))));
  };
  const Rgb left = mid(img, kLShoulder, kLElbow), right = mid(img, kRShoulder, kRElbow);
  const Rgb centre = mid(img, kSpine3, kNeck);
  EXPECT_EQ(centre, s.color);
  EXPECT_GT(Luma(left), Luma(centre) + 30);
  EXPECT_LT(Luma(right), Luma(centre) - 20);
  // Mirrored sides: the tints swap.
  for (int& side : s.side) side = -side;
  const Image mirrored = RenderPose({s}, o);
  EXPECT_EQ(mid(mirrored, kLShoulder, kLElbow), right);
  EXPECT_EQ(mid(mirrored, kRShoulder, kRElbow), left);
}

TEST(Render, FilmstripFramesRowsTogetherOrEach) {
  RenderOptions o = ThreeViews();
  o.views = {View::kFront};
  RenderSkeleton a = MarkedRest(), b = MarkedRest();
  for (Vec3& p : b.positions) p.x() += 1.0;  // walked a metre to its left
  const Image strip = RenderFilmstrip({{a}, {b}}, o, {"A", "B"});
  const int band = 7 * o.text_scale + 14;
  // Head of row 0 vs row 1 (rows split at band + view_height).
  auto head_in_row = [&](const Image& im, int r) {
    Spot s;
    for (int y = band + r * o.view_height; y < band + (r + 1) * o.view_height; ++y)
      for (int x = 0; x < im.width; ++x)
        if (im.At(x, y) == kHead) s.x += x, s.y += y, ++s.count;
    if (s.count) s.x /= s.count, s.y /= s.count;
    return s;
  };
  const Spot h0 = head_in_row(strip, 0), h1 = head_in_row(strip, 1);
  ASSERT_GT(h0.count, 5);
  ASSERT_GT(h1.count, 5);
  EXPECT_GT(h1.x - h0.x, 40);                    // moved right on the image
  EXPECT_NEAR(h1.y - h0.y, o.view_height, 1.0);  // same height within its row
  o.recenter_each_row = true;
  const Image centred = RenderFilmstrip({{a}, {b}}, o);
  const Spot c0 = head_in_row(centred, 0), c1 = head_in_row(centred, 1);
  EXPECT_NEAR(c1.x, c0.x, 1.0);
}

TEST(Render, MarkersAndTextDraw) {
  RenderOptions o = ThreeViews();
  o.views = {View::kFront};
  RenderMarker m;
  m.position = Vec3(0.0, 0.1, 0.0);
  m.color = Rgb{1, 2, 3};
  m.size_px = 9;
  m.rotation = Mat3::Identity();
  const Image img = RenderPose({}, o, {m});
  const Spot sq = Find(img, 0, o.view_width, m.color);
  EXPECT_GE(sq.count, 40);  // ~9x9 minus axis lines over it
  Image t(40, 10, Rgb{255, 255, 255});
  EXPECT_EQ(TextWidth("AB", 1), 11);
  EXPECT_EQ(DrawText(&t, 0, 0, "AB", Rgb{0, 0, 0}, 1), 11);
  EXPECT_EQ(t.At(0, 1), (Rgb{0, 0, 0}));        // 'A' left stroke
  EXPECT_EQ(t.At(2, 3), (Rgb{255, 255, 255}));  // inside 'A'
  EXPECT_EQ(t.At(2, 4), (Rgb{0, 0, 0}));        // 'A' bar
}

TEST(Render, SidesFromNames) {
  const std::vector<int> sides =
      SidesFromNames({"left_wrist", "right_hip", "pelvis", "LeftUpLeg", "RightArm", "LHipJoint",
                      "RHipJoint", "lThigh", "rCollar", "Hand_L", "UpperLeg_R", "LowerBack",
                      "leftEye", "Root", "joint_Root", "LowerArm_L", "Head", "Spine"});
  const std::vector<int> want = {1, -1, 0, 1, -1, 1, -1, 1, -1, 1, -1, 0, 1, 0, 0, 1, 0, 0};
  EXPECT_EQ(sides, want);
  const std::vector<int> smpl = SidesFromNames(Smpl22().names);
  EXPECT_EQ(smpl[smpl::kLeftWrist], 1);
  EXPECT_EQ(smpl[smpl::kRightCollar], -1);
  EXPECT_EQ(smpl[smpl::kHead], 0);
}

TEST(Render, SkeletonFromMotionFrame) {
  const int J = smpl::kNumJoints;
  Motion m = test::RestMotion(2, 30);
  m.translations[J] = Vec3(1.0, 0.5, -2.0);  // frame 1 root position
  const RenderSkeleton r = RenderSkeletonFromMotion(m, 1, Rgb{1, 1, 1}, 2.0);
  const auto rest = Smpl22().RestPositions();
  ASSERT_EQ(r.positions.size(), 22u);
  for (int j = 0; j < J; ++j) {
    const Vec3 want = 2.0 * (rest[j] - rest[0] + Vec3(1.0, 0.5, -2.0));
    EXPECT_NEAR((r.positions[j] - want).norm(), 0, 1e-12) << j;
  }
  EXPECT_EQ(r.side[smpl::kLeftKnee], 1);
  EXPECT_THROW(RenderSkeletonFromMotion(m, 2), Error);
}

TEST(Render, BadInputThrows) {
  RenderSkeleton s = MarkedRest();
  s.parents.pop_back();
  EXPECT_THROW(RenderPose({s}, RenderOptions{}), Error);
  s = MarkedRest();
  s.parents[5] = 40;
  EXPECT_THROW(RenderPose({s}, RenderOptions{}), Error);
  s = MarkedRest();
  s.positions[3].x() = std::nan("");
  EXPECT_THROW(RenderPose({s}, RenderOptions{}), Error);
  RenderOptions o;
  o.views.clear();
  EXPECT_THROW(RenderPose({MarkedRest()}, o), Error);
  o = RenderOptions{};
  o.view_width = 5;
  EXPECT_THROW(RenderPose({MarkedRest()}, o), Error);
}

class RenderPng : public ::testing::Test {
 protected:
  std::size_t EntriesInDir() const {
    return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir_), {}));
  }
  const test::TempDir tmp_{"ap_test_render"};
  const fs::path dir_ = tmp_.path();
};

TEST_F(RenderPng, RoundTripSamePixels) {
  RenderOptions o = ThreeViews();
  o.caption = "SMPL-22 REST";
  const Image img = RenderPose({MarkedRest()}, o);
  const fs::path p = dir_ / "rest.png";
  WritePng(p.string(), img);
  // The file is a PNG of the right size (IHDR read without libpng).
  const std::string bytes = ap::test::Slurp(p);
  ASSERT_GT(bytes.size(), 33u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  auto be32 = [&](std::size_t at) {
    return (static_cast<unsigned>(static_cast<unsigned char>(bytes[at])) << 24) |
           (static_cast<unsigned>(static_cast<unsigned char>(bytes[at + 1])) << 16) |
           (static_cast<unsigned>(static_cast<unsigned char>(bytes[at + 2])) << 8) |
           static_cast<unsigned>(static_cast<unsigned char>(bytes[at + 3]));
  };
  EXPECT_EQ(bytes.substr(12, 4), "IHDR");
  EXPECT_EQ(be32(16), static_cast<unsigned>(img.width));
  EXPECT_EQ(be32(20), static_cast<unsigned>(img.height));
  const Image back = ReadPng(p.string());
  EXPECT_EQ(back.width, img.width);
  EXPECT_EQ(back.height, img.height);
  EXPECT_TRUE(back.pixels == img.pixels);
  EXPECT_EQ(EntriesInDir(), 1u);  // no temporary file left behind
  // Overwriting works and replaces the content.
  const Image small(20, 10, Rgb{9, 8, 7});
  WritePng(p.string(), small);
  const Image back2 = ReadPng(p.string());
  EXPECT_EQ(back2.width, 20);
  EXPECT_EQ(back2.At(19, 9), (Rgb{9, 8, 7}));
}

TEST_F(RenderPng, FailedWritesThrowAndKeepOldFile) {
  const Image img(16, 16, Rgb{1, 2, 3});
  // No such folder.
  const std::string missing = (dir_ / "no_such_dir" / "x.png").string();
  try {
    WritePng(missing, img);
    ADD_FAILURE() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  // The target is a folder: rename fails, the folder and its file stay, no temp file is left.
  const fs::path sub = dir_ / "sub.png";
  fs::create_directories(sub);
  std::ofstream(sub / "keep.txt") << "keep";
  EXPECT_THROW(WritePng(sub.string(), img), Error);
  EXPECT_TRUE(fs::is_directory(sub));
  EXPECT_EQ(ap::test::Slurp(sub / "keep.txt"), "keep");
  EXPECT_EQ(EntriesInDir(), 1u);
  // A bad image does not touch an existing file.
  const fs::path old = dir_ / "old.png";
  std::ofstream(old, std::ios::binary) << "old content";
  Image bad(4, 4);
  bad.pixels.resize(7);
  EXPECT_THROW(WritePng(old.string(), bad), Error);
  EXPECT_EQ(ap::test::Slurp(old), "old content");
  // A read-only folder (meaningless for root, who may write anyway).
  if (::geteuid() != 0) {
    fs::permissions(dir_, fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_THROW(WritePng(old.string(), img), Error);
    fs::permissions(dir_, fs::perms::owner_all);
    EXPECT_EQ(ap::test::Slurp(old), "old content");
  }
  // Reading garbage or a missing file throws.
  EXPECT_THROW(ReadPng(old.string()), Error);
  EXPECT_THROW(ReadPng((dir_ / "none.png").string()), Error);
}

}  // namespace
}  // namespace ap
