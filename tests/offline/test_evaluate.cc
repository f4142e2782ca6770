// Evaluation by streaming replay: passes that replay the first pass's model outputs give the
// numbers of separate runs while running the model once; traces, JSON and errors; the choice of
// an output filter on such replays, and its weights-file copy.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <set>

#include "../motion_fixtures.h"
#include "../runtime/network_fixture.h"
#include "core/error.h"
#include "core/safetensors.h"
#include "core/skeleton.h"
#include "offline/evaluate.h"
#include "offline/smoothing_search.h"
#include "runtime/features.h"
#include "runtime/network.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

std::shared_ptr<const Dataset> SmallData(const std::string& file) {
  const std::string path = test::ScratchDir() / file;
  DatasetInfo info;
  WriteDataset(path, info,
               {MakeSequence(test::Walk(70), "take_a", 3),
                MakeSequence(test::Walk(55, 60, 1.3), "take_b", 3),
                MakeSequence(test::Walk(90, 60, 2.1), "take_c", 3)});
  return Dataset::Load(path);
}

// A stateful stand-in for a network: its pose depends on the features and on how many frames
// it has seen since its last reset, so a wrong replay (order, reset, another stream) shows.
// With 135 outputs it also regresses the pelvis position relative to the head.
class StubModel : public FrameModel {
 public:
  StubModel(std::atomic<int>* pushes, int trackers, int outputs)
      : pushes_(pushes), trackers_(trackers), outputs_(outputs) {}
  int num_trackers() const override { return trackers_; }
  int output_dim() const override { return outputs_; }
  void Reset() override { seen_ = 0; }
  void Push(const float* features, float* out) override {
    ++*pushes_;
    const double a = 0.01 * static_cast<double>(seen_++) + static_cast<double>(features[0]);
    std::array<Mat3, J> local;
    local.fill(Mat3::Identity());
    local[0] = AxisRotation(1, 0.3 * std::sin(a));
    local[smpl::kLeftShoulder] = AxisRotation(2, 0.7 * std::sin(2 * a));
    local[smpl::kRightElbow] = AxisRotation(1, 0.9 * std::cos(a));
    local[smpl::kLeftKnee] = AxisRotation(0, 0.4 * std::sin(a));
    PoseTargets(local.data(), out);
    if (outputs_ > kTargetDim) {
      out[132] = static_cast<float>(0.05 * std::sin(a));
      out[133] = -0.6f;
      out[134] = static_cast<float>(0.1 * std::cos(a));
    }
  }

 private:
  std::atomic<int>* pushes_;
  int trackers_, outputs_;
  long seen_ = 0;
};

struct Counting {
  std::atomic<int> models{0}, pushes{0};
  FrameModelFactory Factory(int trackers = 3, int outputs = kTargetDim) {
    return [this, trackers, outputs] {
      ++models;
      return std::make_unique<StubModel>(&pushes, trackers, outputs);
    };
  }
};

void ExpectSame(const SequenceMetrics& a, const SequenceMetrics& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.frames, b.frames);
  EXPECT_EQ(a.mpjre_deg, b.mpjre_deg);
  EXPECT_EQ(a.mpjre_geodesic_deg, b.mpjre_geodesic_deg);
  EXPECT_EQ(a.mpjpe_cm, b.mpjpe_cm);
  EXPECT_EQ(a.mpjve_cms, b.mpjve_cms);
  EXPECT_EQ(a.jitter, b.jitter);
  EXPECT_EQ(a.jitter_gt, b.jitter_gt);
  EXPECT_EQ(a.hpe_cm, b.hpe_cm);
  EXPECT_EQ(a.upe_cm, b.upe_cm);
  EXPECT_EQ(a.lpe_cm, b.lpe_cm);
  EXPECT_EQ(a.rootpe_cm, b.rootpe_cm);
  EXPECT_EQ(a.foot_skate_cms, b.foot_skate_cms);
  EXPECT_EQ(a.joint_pe_cm, b.joint_pe_cm);
}

TEST(Evaluate, ReplayedIkPassEqualsSeparateRunsAndRunsTheModelOnce) {
  const auto data = SmallData("eval-replay.apds");
  EngineOptions no_ik, ik;
  no_ik.ik = false;
  EvalOptions eo;
  eo.trace = "take_b";
  Counting both;
  const auto r = Evaluate(both.Factory(), {no_ik, ik}, *data, eo);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(both.models, 3);  // one model per sequence, not per pass
  EXPECT_EQ(both.pushes, 70 + 55 + 90);
  Counting one, two;
  const auto a = Evaluate(one.Factory(), {no_ik}, *data, eo);
  const auto b = Evaluate(two.Factory(), {ik}, *data, eo);
  EXPECT_EQ(one.pushes + two.pushes, 2 * (70 + 55 + 90));
  for (std::size_t i = 0; i < 3; ++i) {
    ExpectSame(r[0].sequences[i], a[0].sequences[i]);
    ExpectSame(r[1].sequences[i], b[0].sequences[i]);
  }
  ExpectSame(r[0].mean, a[0].mean);
  ExpectSame(r[1].mean, b[0].mean);
  ASSERT_TRUE(r[1].trace && b[0].trace);
  EXPECT_EQ(r[1].trace->mpjpe_cm, b[0].trace->mpjpe_cm);
  EXPECT_EQ(r[1].trace->hpe_cm, b[0].trace->hpe_cm);
  // The passes differ where IK acts: the hands. (The stub's arms are off the trackers.)
  EXPECT_GT(r[0].mean.hpe_cm, 1.0);
  EXPECT_LT(r[1].mean.hpe_cm, 0.5 * r[0].mean.hpe_cm);
  EXPECT_FALSE(r[0].engine.ik);
  EXPECT_TRUE(r[1].engine.ik);
}

TEST(Evaluate, ReplayKeepsARegressedPelvisPosition) {
  const auto data = SmallData("eval-replay-135.apds");
  EngineOptions no_ik, ik;
  no_ik.ik = false;
  Counting both, one;
  const auto r = Evaluate(both.Factory(3, 135), {no_ik, ik}, *data);
  const auto b = Evaluate(one.Factory(3, 135), {ik}, *data);
  ExpectSame(r[1].mean, b[0].mean);
  Counting head;  // the same poses placed under the head: another root error
  EXPECT_NE(Evaluate(head.Factory(), {ik}, *data)[0].mean.rootpe_cm, b[0].mean.rootpe_cm);
}

TEST(Evaluate, ReplayChecksThatThePassesFeedTheSameInput) {
  const auto data = SmallData("eval-mismatch.apds");
  EngineOptions a, b;
  b.model_fps = 30;  // another frame rate: other model frames, so the recording does not fit
  Counting c;
  EXPECT_THROW(Evaluate(c.Factory(), {a, b}, *data), Error);
}

TEST(Evaluate, TraceKeepsThatTakesFramesAndUnknownNamesAreErrors) {
  const auto data = SmallData("eval-trace.apds");
  EvalOptions eo;
  eo.trace = "take_c";
  Counting c;
  const auto r = Evaluate(c.Factory(), {EngineOptions{}}, *data, eo);
  ASSERT_TRUE(r[0].trace);
  EXPECT_EQ(r[0].trace->name, "take_c");
  ASSERT_EQ(r[0].trace->mpjpe_cm.size(), 90u);
  double sum = 0;
  for (double v : r[0].trace->mpjpe_cm) sum += v;
  EXPECT_NEAR(sum / 90, r[0].sequences[2].mpjpe_cm, 1e-9);
  eo.trace = "no_such_take";
  try {
    Evaluate(c.Factory(), {EngineOptions{}}, *data, eo);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_take"), std::string::npos) << e.what();
  }
  EXPECT_THROW(Evaluate(c.Factory(4), {EngineOptions{}}, *data), Error);  // 4 trackers vs 3
  EXPECT_THROW(Evaluate(c.Factory(), {}, *data), Error);                  // no passes
}

TEST(Evaluate, JsonHoldsPerJointErrorsAndTraceAndReadsBack) {
  const auto data = SmallData("eval-json.apds");
  EvalOptions eo;
  eo.trace = "take_a";
  Counting c;
  const auto r = Evaluate(c.Factory(), {EngineOptions{}}, *data, eo);
  const nlohmann::json j = EvalToJson(r[0], false);
  ASSERT_EQ(j["per_joint_mpjpe_cm"].size(), 22u);
  EXPECT_EQ(j["per_joint_mpjpe_cm"][20].get<double>(), r[0].mean.joint_pe_cm[20]);
  EXPECT_EQ(j["joints"][20], "left_wrist");
  EXPECT_EQ(j["ik"], "analytic");
  EXPECT_EQ(j["n_sequences"], 3);
  EXPECT_EQ(j["trace"]["name"], "take_a");
  EXPECT_EQ(j["trace"]["mpjpe_cm"].size(), 70u);
  EXPECT_FALSE(j.contains("per_sequence"));
  ExpectSame(MetricsFromJson(j, "x"), [&] {
    SequenceMetrics m = r[0].mean;
    m.name = "";
    return m;
  }());
  nlohmann::json broken = j;
  broken.erase("hpe_cm");
  try {
    MetricsFromJson(broken, "p1/x.json: ik");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "p1/x.json: ik: no 'hpe_cm'");
  }
  broken = j;
  broken["per_joint_mpjpe_cm"] = {1, 2};
  EXPECT_THROW(MetricsFromJson(broken, "x"), Error);
}

TEST(Evaluate, ScoresTheChosenSequencesInTheirOrder) {
  const auto data = SmallData("eval-subset.apds");
  Counting all, some;
  const auto full = Evaluate(all.Factory(), {EngineOptions{}}, *data);
  EvalOptions eo;
  eo.sequences = {2, 0};
  const auto r = Evaluate(some.Factory(), {EngineOptions{}}, *data, eo);
  EXPECT_EQ(some.pushes, 90 + 70);
  ASSERT_EQ(r[0].sequences.size(), 2u);
  ExpectSame(r[0].sequences[0], full[0].sequences[2]);
  ExpectSame(r[0].sequences[1], full[0].sequences[0]);
  EXPECT_EQ(r[0].mean.frames, 160u);
  eo.max_sequences = 1;  // the first of the chosen ones
  const auto one = Evaluate(some.Factory(), {EngineOptions{}}, *data, eo);
  ASSERT_EQ(one[0].sequences.size(), 1u);
  EXPECT_EQ(one[0].sequences[0].name, "take_c");
  eo.sequences = {3};
  try {
    Evaluate(some.Factory(), {EngineOptions{}}, *data, eo);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("index 3 is out of range"), std::string::npos) << e.what();
  }
}

TEST(Evaluate, TwistedInputsStayAMotionOfTheSameJointPositions) {
  const auto ds = SmallData("twist.apds");
  const SequenceView& s = (*ds)[2];  // 90 frames, 1.5 s
  auto frames = TrackersFromSequence(s, 3, 60);
  const auto plain = frames;
  std::vector<Vec3> aa(s.frames * J);
  for (std::size_t k = 0; k < aa.size(); ++k)
    aa[k] = Vec3(s.local_aa[3 * k], s.local_aa[3 * k + 1], s.local_aa[3 * k + 2]);
  TwistTrackerFrames(&frames, &aa, 3, 40);
  // FK of the twisted ground truth: the same joint positions, and the leaf joints' world
  // rotations are the twisted trackers'.
  std::vector<Mat3> local(aa.size()), global(aa.size());
  std::vector<Vec3> root(s.frames), pos(aa.size());
  for (std::size_t k = 0; k < aa.size(); ++k) local[k] = AxisAngleToMatrix(aa[k]);
  for (std::size_t f = 0; f < s.frames; ++f)
    root[f] = Vec3(s.root[3 * f], s.root[3 * f + 1], s.root[3 * f + 2]) - Smpl22().offsets[0];
  ForwardKinematics(Smpl22(), local.data(), root.data(), s.frames, global.data(), pos.data());
  double max_turn = 0;
  for (std::size_t f = 0; f < s.frames; ++f) {
    for (int j = 0; j < J; ++j) {
      const Vec3 p(s.positions[3 * (f * J + j)], s.positions[3 * (f * J + j) + 1],
                   s.positions[3 * (f * J + j) + 2]);
      EXPECT_LT((pos[f * J + j] - p).norm(), 1e-5) << "frame " << f << " joint " << j;
    }
    const int leaves[] = {smpl::kHead, smpl::kLeftWrist, smpl::kRightWrist};
    for (int i = 0; i < 3; ++i) {
      const Mat3 tracker = frames[f].trackers[i].rotation.toRotationMatrix();
      EXPECT_LT((global[f * J + leaves[i]] - tracker).norm(), 1e-5) << "frame " << f;
      const Mat3 before = plain[f].trackers[i].rotation.toRotationMatrix();
      max_turn = std::max(max_turn, Eigen::AngleAxisd(before.transpose() * tracker).angle());
    }
  }
  // The head's twist, 40 deg * sin(2 pi t / 3 s), peaks at t = 0.75 s.
  EXPECT_NEAR(max_turn, 40 * kPi / 180, 1e-3);
}

// The stub with the left hip swinging by +-0.15 rad every other frame: jitter to filter.
class JitteryStub : public StubModel {
 public:
  using StubModel::StubModel;
  void Push(const float* features, float* out) override {
    StubModel::Push(features, out);
    const Mat3 hip = AxisRotation(0, (frame_++ % 2) ? 0.15 : -0.15);
    const Vec6 d = MatrixToSixD(hip);
    for (int k = 0; k < 6; ++k) out[6 * smpl::kLeftHip + k] = static_cast<float>(d[k]);
  }
  void Reset() override {
    StubModel::Reset();
    frame_ = 0;
  }

 private:
  long frame_ = 0;
};

TEST(SmoothingSearch, ChoosesTheSmoothestFilterWithinTheMpjpeLimit) {
  const auto ds = SmallData("smoothing.apds");
  std::atomic<int> pushes{0};
  const FrameModelFactory make = [&] { return std::make_unique<JitteryStub>(&pushes, 3, 132); };
  SmoothingSearchOptions o;
  o.min_cutoffs_hz = {2, 8};
  o.betas = {0, 3};
  o.twists_deg = {0, 40};
  o.max_mpjpe_increase = 10;  // MPJVE alone decides
  o.part_cutoffs_hz = {};     // stage 1 only
  const SmoothingSearchResult r = SearchSmoothing(make, *ds, {0, 1, 2}, o);
  ASSERT_EQ(r.candidates.size(), 5u);
  EXPECT_EQ(r.stage1, 5u);
  EXPECT_EQ(pushes.load(), 2 * (70 + 55 + 90));  // the model ran once per twist
  EXPECT_FALSE(r.candidates[0].params.enabled());
  for (const SmoothingCandidate& c : r.candidates) {
    ASSERT_EQ(c.per_twist.size(), 2u);
    EXPECT_NEAR(c.mean_mpjve_cms, 0.5 * (c.per_twist[0].mpjve_cms + c.per_twist[1].mpjve_cms),
                1e-9);
    EXPECT_LE(r.candidates[r.best].mean_mpjve_cms, c.mean_mpjve_cms);
  }
  EXPECT_TRUE(r.candidates[r.best].params.enabled());
  EXPECT_LT(r.candidates[r.best].mean_mpjve_cms, 0.5 * r.candidates[0].mean_mpjve_cms);
  EXPECT_NE(SmoothingSearchTable(r, o).find("<- chosen"), std::string::npos);
  // With no MPJPE allowance only filters at least as accurate as none qualify.
  o.max_mpjpe_increase = 0;
  const SmoothingSearchResult strict = SearchSmoothing(make, *ds, {0, 1, 2}, o);
  for (const SmoothingCandidate& c : strict.candidates)
    EXPECT_EQ(c.eligible, c.mean_mpjpe_cm <= strict.candidates[0].mean_mpjpe_cm);
  EXPECT_TRUE(strict.candidates[strict.best].eligible);
  EXPECT_LE(strict.candidates[strict.best].mean_mpjpe_cm, strict.candidates[0].mean_mpjpe_cm);
}

// Stage 2 scores every combination of a cutoff per part (or off) with stage 1's beta, skips
// what stage 1 scored, runs the model once more per twist, and can only improve on stage 1.
// Only the left hip jitters, so the chosen filter smooths the legs.
TEST(SmoothingSearch, PerPartStageCombinesACutoffPerBodyPart) {
  const auto ds = SmallData("smoothing-parts.apds");
  std::atomic<int> pushes{0};
  const FrameModelFactory make = [&] { return std::make_unique<JitteryStub>(&pushes, 3, 132); };
  SmoothingSearchOptions o;
  o.min_cutoffs_hz = {2, 8};
  o.betas = {0};
  o.twists_deg = {0, 40};
  o.part_cutoffs_hz = {2, 8, 16};
  const SmoothingSearchResult r = SearchSmoothing(make, *ds, {0, 1, 2}, o);
  EXPECT_EQ(pushes.load(), 2 * 2 * (70 + 55 + 90));  // once per twist in each stage
  ASSERT_EQ(r.stage1, 3u);
  // 4 settings per part, 64 combinations; off, 2 and 8 everywhere were stage 1's.
  ASSERT_EQ(r.candidates.size(), r.stage1 + 64 - 3);
  std::set<std::string> names;
  for (const SmoothingCandidate& c : r.candidates) {
    EXPECT_TRUE(names.insert(SmoothingToString(c.params)).second) << "scored twice";
    EXPECT_EQ(c.per_twist.size(), 2u);
    for (const OneEuroParams& p : c.params.part) EXPECT_EQ(p.beta, 0);
    if (c.eligible) {
      EXPECT_LE(r.candidates[r.best].mean_mpjve_cms, c.mean_mpjve_cms);
    }
  }
  EXPECT_TRUE(names.count("trunk=off;legs=16,0,1;arms=8,0,1"));
  const SmoothingCandidate& best = r.candidates[r.best];
  EXPECT_TRUE(best.eligible);
  EXPECT_TRUE(best.params[BodyPart::kLegs].enabled()) << SmoothingToString(best.params);
  for (std::size_t i = 0; i < r.stage1; ++i)
    if (r.candidates[i].eligible) {
      EXPECT_LE(best.mean_mpjve_cms, r.candidates[i].mean_mpjve_cms);
    }
  const std::string table = SmoothingSearchTable(r, o, 5);
  EXPECT_NE(table.find("per part (61 combinations"), std::string::npos) << table;
  EXPECT_NE(table.find("<- chosen"), std::string::npos);
}

TEST(SmoothingSearch, RefusesAnEmptyOrBadGrid) {
  const auto ds = SmallData("smoothing-bad.apds");
  Counting c;
  auto message = [&](const SmoothingSearchOptions& o) {
    try {
      SearchSmoothing(c.Factory(), *ds, {0}, o);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  SmoothingSearchOptions o;
  o.betas = {};
  EXPECT_NE(message(o).find("grid of cutoffs and betas is empty"), std::string::npos);
  o = {};
  o.twists_deg = {};
  EXPECT_NE(message(o).find("no twist"), std::string::npos);
  o = {};
  o.min_cutoffs_hz = {0};
  EXPECT_NE(message(o).find("0 Hz is the filter off"), std::string::npos);
  o = {};
  o.betas = {-2};
  EXPECT_NE(message(o).find("beta"), std::string::npos);
  o = {};
  o.part_cutoffs_hz = {8, 0};
  EXPECT_NE(message(o).find("part cutoff must be"), std::string::npos);
  EXPECT_EQ(c.models.load(), 0);  // nothing ran
}

TEST(SmoothingSearch, WeightsCopyKeepsTensorsAndMetadataAndFailsSafely) {
  const std::string dir = test::ScratchDir().path();
  const std::string in = dir + "/weights-in.safetensors", out = dir + "/weights-out.safetensors";
  const NetworkConfig c = TinyConfig(Variant::kStreaming);  // part F16 (kept as F16 by the copy)
  SafeTensorsWriter w;
  for (const auto& [name, v] : RandomTensors(c, 3))
    w.Add(name, v.first, v.second.data(),
          name.find("bias") != std::string::npos ? TensorDType::kF16 : TensorDType::kF32);
  w.SetMetadata("config", ConfigJson(c));
  w.SetMetadata("smoothing", "off");
  w.Write(in);
  WriteWeightsWithSmoothing(in, out, ParseSmoothing("20,1,1"));
  const SafeTensors src = SafeTensors::Load(in), dst = SafeTensors::Load(out);
  EXPECT_EQ(dst.Names(), src.Names());
  for (const std::string& name : src.Names()) {
    EXPECT_EQ(dst.Floats(name), src.Floats(name)) << name;
    EXPECT_EQ(dst.Info(name).dtype, src.Info(name).dtype) << name;
  }
  EXPECT_EQ(dst.Meta("config"), ConfigJson(c));
  // The copy is sealed (docs/weights-format.md) and loads.
  EXPECT_FALSE(dst.Meta(kSelfCheckKey).empty());
  EXPECT_EQ(PoseNetwork::Load(out).config().smoothing.enabled(), true);
  EXPECT_EQ(dst.Meta("smoothing"), "20,1,1");
  // In place, then a failure: a missing input leaves the output as it was.
  WriteWeightsWithSmoothing(out, out, ParseSmoothing("8,0,1;legs=4,0,1"));
  EXPECT_EQ(SafeTensors::Load(out).Meta("smoothing"), "trunk=8,0,1;legs=4,0,1;arms=8,0,1");
  EXPECT_THROW(WriteWeightsWithSmoothing(dir + "/missing.safetensors", out, ParseSmoothing("4,0")),
               Error);
  EXPECT_THROW(WriteWeightsWithSmoothing(in, out, SmoothingParams::All({-4, 0, 1})), Error);
  EXPECT_EQ(SafeTensors::Load(out).Meta("smoothing"), "trunk=8,0,1;legs=4,0,1;arms=8,0,1");
  EXPECT_THROW(
      WriteWeightsWithSmoothing(in, dir + "/no/such/dir/w.safetensors", ParseSmoothing("4,0")),
      Error);
}

}  // namespace
}  // namespace ap
