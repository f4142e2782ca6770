// The methods run, eval, smooth and serve build from one description (offline/pose_method.h):
// names both ways; each method's engine gives the bodies of an engine built by hand on the same
// model; a group of users on a baseline is that baseline's engine per user; what a method
// lacks is an error that names it. Also the motion a stream of bodies becomes
// (AppendBodyFrame) and its metrics against a ground truth (CompareMotions).
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "../file_fixtures.h"
#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "offline/dataset.h"
#include "offline/metrics.h"
#include "offline/pose_method.h"
#include "offline/take_trackers.h"
#include "runtime/network_model.h"
#include "runtime/procedural_pose.h"

namespace ap {
namespace {

const std::string kModel = std::string(AP_SOURCE_DIR) + "/models/avatarposer.safetensors";

// The tracker stream of a synthetic walk (the trackers of its SMPL-22 body).
std::vector<TrackerFrame> WalkTrackers(std::size_t frames, double phase) {
  return TrackersFromMotion(test::Walk(frames, 60, phase)).frames;
}

std::string ErrorOf(const MethodOptions& o) {
  try {
    MakePoseMethod(o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Every body of `engine` over `frames`, as one motion.
Motion Bodies(PoseEngine* engine, const std::vector<TrackerFrame>& frames) {
  Motion m;
  m.skeleton = Smpl22();
  m.fps = engine->options().model_fps;
  for (const TrackerFrame& f : frames) {
    engine->Push(f);
    for (const BodyPose& b : engine->produced()) AppendBodyFrame(b, &m);
  }
  return m;
}

void ExpectSameMotion(const Motion& a, const Motion& b) {
  ASSERT_EQ(a.num_frames, b.num_frames);
  ASSERT_GT(a.num_frames, 0u);
  for (std::size_t k = 0; k < a.rotations.size(); ++k) {
    ASSERT_LT((a.rotations[k] - b.rotations[k]).norm(), 1e-12) << "entry " << k;
    ASSERT_LT((a.translations[k] - b.translations[k]).norm(), 1e-12) << "entry " << k;
  }
}

TEST(PoseMethod, NamesBothWays) {
  ASSERT_EQ(MethodNames(), (std::vector<std::string>{"network", "ik-only", "knn"}));
  for (const std::string& n : MethodNames()) {
    MethodKind k = MethodKind::kKnn;
    ASSERT_TRUE(ParseMethod(n, &k)) << n;
    EXPECT_EQ(MethodName(k), n);
  }
  MethodKind k = MethodKind::kIkOnly;
  EXPECT_FALSE(ParseMethod("gru", &k));
  EXPECT_EQ(k, MethodKind::kIkOnly);
}

TEST(PoseMethod, TheNetworkIsTheWeightsFilesEngine) {
  MethodOptions o;
  o.model = kModel;
  const PoseMethod m = MakePoseMethod(o);
  EXPECT_EQ(m.label, kModel);
  EXPECT_EQ(m.num_trackers, 3);
  ASSERT_TRUE(m.network);
  EXPECT_NE(m.description.find("products"), std::string::npos) << m.description;
  const auto frames = WalkTrackers(150, 0);
  EngineOptions eo;
  const auto engine = MakeEngine(m, eo);
  PoseEngine by_hand(std::make_unique<NetworkFrameModel>(PoseNetwork::Load(kModel)), eo);
  ExpectSameMotion(Bodies(engine.get(), frames), Bodies(&by_hand, frames));
}

TEST(PoseMethod, AGroupOnABaselineIsItsEnginePerUser) {
  MethodOptions o;
  o.kind = MethodKind::kIkOnly;
  const PoseMethod m = MakePoseMethod(o);
  EXPECT_EQ(m.label, "ik-only");
  EXPECT_FALSE(m.network);
  const auto group = MakeEngineGroup(m, 2, EngineOptions{});
  ASSERT_EQ(group->max_users(), 2);
  const auto a = WalkTrackers(90, 0), b = WalkTrackers(90, 1.7);
  Motion ga, gb;
  ga.skeleton = gb.skeleton = Smpl22();
  for (std::size_t i = 0; i < a.size(); ++i) {
    const int users[2] = {0, 1};
    const TrackerFrame frames[2] = {a[i], b[i]};
    group->Push(users, frames, 2);
    for (const BodyPose& p : group->engine(0).produced()) AppendBodyFrame(p, &ga);
    for (const BodyPose& p : group->engine(1).produced()) AppendBodyFrame(p, &gb);
  }
  auto alone = MakeProceduralEngine();
  ExpectSameMotion(ga, Bodies(alone.get(), a));
  alone = MakeProceduralEngine();
  ExpectSameMotion(gb, Bodies(alone.get(), b));
  EXPECT_THROW(MakeEngineGroup(m, 0, EngineOptions{}), Error);
}

TEST(PoseMethod, KnnOnItsOwnTakeFindsItsFrames) {
  test::TempDir dir("ap_pose_method");
  const std::string data = dir / "walk.apds";
  WriteDataset(data, DatasetInfo{}, {MakeSequence(test::Walk(120), "walk", 3)});
  MethodOptions o;
  o.kind = MethodKind::kKnn;
  o.knn_data = data;
  o.knn_stride = 1;
  o.knn.k = 1;
  const PoseMethod m = MakePoseMethod(o);
  EXPECT_NE(m.description.find("120 entries"), std::string::npos) << m.description;
  EngineOptions eo;
  eo.ik = false;
  const auto engine = MakeEngine(m, eo);
  const Motion got = Bodies(engine.get(), WalkTrackers(120, 0));
  Motion truth = test::Walk(120);
  const SequenceMetrics s = CompareMotions("walk", got, truth);
  EXPECT_EQ(s.frames, got.num_frames);
  EXPECT_LT(s.mpjre_deg, 0.01);  // every frame is its own nearest neighbour
}

TEST(PoseMethod, WhatAMethodLacksIsNamed) {
  MethodOptions o;
  EXPECT_NE(ErrorOf(o).find("needs a weights file"), std::string::npos) << ErrorOf(o);
  o.model = "/nonexistent/model.safetensors";
  EXPECT_NE(ErrorOf(o).find("/nonexistent/model.safetensors: no such weights file"),
            std::string::npos)
      << ErrorOf(o);
  o = {};
  o.kind = MethodKind::kKnn;
  EXPECT_NE(ErrorOf(o).find("needs a training set"), std::string::npos) << ErrorOf(o);
  o.knn_data = "/nonexistent/train.apds";
  EXPECT_NE(ErrorOf(o).find("/nonexistent/train.apds"), std::string::npos) << ErrorOf(o);
}

TEST(CompareMotions, ScoresTheFramesBothHaveAndRefusesOthers) {
  const Motion truth = test::Walk(100);
  Motion pred = test::Walk(80);
  const SequenceMetrics same = CompareMotions("walk", pred, truth);
  EXPECT_EQ(same.frames, 80u);
  EXPECT_NEAR(same.mpjpe_cm, 0, 1e-9);
  for (std::size_t f = 0; f < pred.num_frames; ++f)
    pred.translations[f * smpl::kNumJoints] += Vec3(0, 0.02, 0);  // the body 2 cm higher
  EXPECT_NEAR(CompareMotions("walk", pred, truth).mpjpe_cm, 2.0, 1e-6);
  Motion slow = pred;
  slow.fps = 30;
  EXPECT_THROW(CompareMotions("walk", slow, truth), Error);
  Motion none = pred;
  none.num_frames = 0;
  none.rotations.clear();
  none.translations.clear();
  EXPECT_THROW(CompareMotions("walk", none, truth), Error);
}

}  // namespace
}  // namespace ap
