// Tests of the libtorch trainer: network size and names, the fast paths against plain torch,
// torch FK against core FK, training drives the loss down (both variants), exact resume from a
// checkpoint, export to safetensors and reproduction of the outputs by a plain C++ forward.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include "../file_fixtures.h"
#include "../model_fixtures.h"
#include "core/error.h"
#include "core/safetensors.h"
#include "core/skeleton.h"
#include "offline/train/model.h"
#include "offline/train/synthetic_source.h"
#include "offline/train/trainer.h"
#include "runtime/features.h"
#include "runtime/network.h"

namespace ap {
namespace {

namespace fs = std::filesystem;

// A path for a run's folder (not made yet) in this process's scratch folder.
fs::path RunDir(const std::string& name) {
  fs::path p = test::ScratchDir() / name;
  fs::remove_all(p);
  return p;
}

ModelConfig SmallModel(Variant variant = Variant::kPaper) {
  return test::WithArch<ModelConfig>(test::SmallArch(variant));
}

TrainConfig SmallRun(const std::string& dir, Variant variant, int iterations) {
  TrainConfig c;
  c.model = SmallModel(variant);
  c.train.batch = 32;
  c.train.iterations = iterations;
  c.train.lr = 2e-3;
  c.train.lr_step = 1000;
  c.run.out_dir = dir;
  c.run.threads = 1;
  c.run.progress = false;
  c.run.val_every = 100;
  c.run.val_windows = 64;
  c.run.log_every = 20;
  c.run.checkpoint_every = 1000;
  c.data.synthetic = true;
  c.data.synthetic_sequences = 16;
  c.data.synthetic_frames = 200;
  return c;
}

TEST(TrainModel, PaperConfigHasAbout4MParameters) {
  const ModelConfig m;  // defaults = paper
  const long long n = CountParameters(m);
  std::cout << "paper model parameters: " << n << "\n";
  EXPECT_GE(n, 3900000);
  EXPECT_LE(n, 4300000);
  // Exact count from the layer sizes.
  const long long D = 256, F = 54, ff = 2048;
  const long long layer = 3 * D * D + 3 * D + D * D + D + D * ff + ff + ff * D + D + 4 * D;
  const long long expect =
      F * D + D + 3 * layer + (D * 256 + 256 + 256 * 6 + 6) + (D * 256 + 256 + 256 * 126 + 126);
  EXPECT_EQ(n, expect);
}

TEST(TrainModel, TensorNamesFollowPyTorch) {
  AvatarPoserNet net(ModelConfig{});
  std::map<std::string, std::vector<int64_t>> shapes;
  for (const auto& p : net->named_parameters()) shapes[p.key()] = p.value().sizes().vec();
  EXPECT_EQ(shapes["linear_embedding.weight"], (std::vector<int64_t>{256, 54}));
  EXPECT_EQ(shapes["transformer_encoder.layers.0.self_attn.in_proj_weight"],
            (std::vector<int64_t>{768, 256}));
  EXPECT_EQ(shapes["transformer_encoder.layers.2.self_attn.out_proj.bias"],
            (std::vector<int64_t>{256}));
  EXPECT_EQ(shapes["transformer_encoder.layers.1.linear1.weight"],
            (std::vector<int64_t>{2048, 256}));
  EXPECT_EQ(shapes["transformer_encoder.layers.1.norm2.weight"], (std::vector<int64_t>{256}));
  EXPECT_EQ(shapes["stabilizer.2.weight"], (std::vector<int64_t>{6, 256}));
  EXPECT_EQ(shapes["joint_rotation_decoder.2.bias"], (std::vector<int64_t>{126}));
  EXPECT_EQ(shapes.size(), 2u + 3u * 12u + 8u);
}

TEST(TrainModel, FastGemmMatchesTorchOpsWithGradients) {
  if (!FastGemmAvailable()) GTEST_SKIP() << "dnnl_sgemm not found";
  torch::manual_seed(3);
  torch::Tensor x = torch::randn({5, 7, 9}, torch::requires_grad());
  torch::Tensor w = torch::randn({11, 9}, torch::requires_grad());
  torch::Tensor b = torch::randn({11}, torch::requires_grad());
  torch::Tensor a = torch::randn({6, 4, 8}, torch::requires_grad());
  torch::Tensor c = torch::randn({6, 5, 8}, torch::requires_grad());
  torch::Tensor e = torch::randn({6, 8, 3}, torch::requires_grad());
  auto run = [&](bool fast) {
    SetFastGemm(fast);
    torch::Tensor y = LinearOp(x, w, b);
    torch::Tensor s = BmmOp(a, c, true);
    torch::Tensor t = BmmOp(a, e, false);
    (y.sin().sum() + s.cos().sum() + (t * t).sum()).backward();
    std::vector<torch::Tensor> out = {y.detach(), s.detach(), t.detach()};
    for (torch::Tensor* p : {&x, &w, &b, &a, &c, &e}) {
      out.push_back(p->grad().clone());
      p->mutable_grad().zero_();
    }
    return out;
  };
  auto fast = run(true), ref = run(false);
  SetFastGemm(true);
  for (size_t i = 0; i < ref.size(); ++i)
    EXPECT_TRUE(torch::allclose(fast[i], ref[i], 1e-4, 1e-4)) << "output " << i;
}

TEST(TrainModel, DropoutMaskIsFairAndSeeded) {
  torch::Tensor x = torch::ones({1000, 100});
  torch::manual_seed(4);
  torch::Tensor a = DropoutOp(x, 0.1, true);
  torch::manual_seed(4);
  torch::Tensor b = DropoutOp(x, 0.1, true);
  EXPECT_TRUE(torch::equal(a, b));
  const double zeros = (a == 0).sum().item<double>() / 1e5;
  EXPECT_NEAR(zeros, 0.1, 0.005);
  EXPECT_NEAR(a.max().item<float>(), 1.0 / 0.9, 1e-6);
  EXPECT_TRUE(torch::equal(DropoutOp(x, 0.1, false), x));
  torch::Tensor r = torch::randn({50});
  EXPECT_TRUE(torch::equal(ReluOp(r), torch::relu(r)));
}

// The velocity term sees only how the error changes from frame to frame of a window.
TEST(TrainLoss, VelocityTermSeesOnlyFrameToFrameChange) {
  torch::manual_seed(3);
  const int64_t B = 2, T = 5;
  TorchFk fk(torch::kCPU);
  // Targets: identity rotations (6D of I), the left elbow bending over the frames.
  torch::Tensor target =
      torch::tensor({1.f, 0.f, 0.f, 0.f, 1.f, 0.f}).repeat({B * T, smpl::kNumJoints});
  for (int64_t f = 0; f < B * T; ++f) {
    const double a = 0.2 * static_cast<double>(f % T);
    target[f][6 * smpl::kLeftElbow + 1] = static_cast<float>(std::sin(a));
    target[f][6 * smpl::kLeftElbow + 0] = static_cast<float>(std::cos(a));
    target[f][6 * smpl::kLeftElbow + 3] = static_cast<float>(-std::sin(a));
    target[f][6 * smpl::kLeftElbow + 4] = static_cast<float>(std::cos(a));
  }
  LossConfig with, without;
  with.w_vel = 10;
  // A constant pose error (the same right-shoulder rotation in every frame, the right arm
  // still): no velocity error.
  torch::Tensor still = target.clone();
  still.narrow(1, 6 * smpl::kRightShoulder, 6) += torch::tensor({0.f, 0.3f, 0.f, -0.3f, 0.f, 0.f});
  EXPECT_NEAR(AvatarPoserLoss(still, target, with, fk, ModelArch{}, T).total.item<double>(),
              AvatarPoserLoss(still, target, without, fk, ModelArch{}, T).total.item<double>(),
              1e-6);
  // An error that changes from frame to frame: the term adds to the loss, and only with
  // windows (window 1 treats the rows as unrelated frames).
  torch::Tensor moving = target.clone();
  for (int64_t f = 0; f < B * T; ++f)
    moving[f].narrow(0, 6 * smpl::kLeftShoulder, 6) +=
        torch::tensor({0.f, 0.3f, 0.f, -0.3f, 0.f, 0.f}) * static_cast<float>(f % 2);
  const double base =
      AvatarPoserLoss(moving, target, without, fk, ModelArch{}, T).total.item<double>();
  EXPECT_GT(AvatarPoserLoss(moving, target, with, fk, ModelArch{}, T).total.item<double>(),
            base + 1e-3);
  EXPECT_NEAR(AvatarPoserLoss(moving, target, with, fk, ModelArch{}, 1).total.item<double>(), base,
              1e-6);
  // The paper model predicts one frame per window: the term is a configuration error there.
  EXPECT_THROW(TrainConfig::FromJson(R"({"loss": {"w_vel": 1}})"), Error);
  EXPECT_NO_THROW(
      TrainConfig::FromJson(R"({"model": {"variant": "streaming"}, "loss": {"w_vel": 1}})"));
}

// The foot-contact terms: the cross-entropy of the logits against the ground truth's contacts,
// and the slide of a foot that stands in two consecutive frames (body under the head); neither
// is there without foot_contacts.
TEST(TrainLoss, FootContactTermsSeeContactsAndSlidingFeet) {
  torch::manual_seed(5);
  const int64_t T = 6, N = 2 * T;
  const TorchFk fk(torch::kCPU);
  torch::Tensor target = torch::zeros({N, 132});
  target.narrow(1, 0, 132).view({N, 22, 6}).select(2, 0).fill_(1);
  target.narrow(1, 0, 132).view({N, 22, 6}).select(2, 4).fill_(1);  // identity rotations
  ModelArch arch;
  arch.variant = Variant::kStreaming;
  arch.foot_contacts = true;
  torch::Tensor still = torch::cat({target, torch::zeros({N, 2})}, 1);
  torch::Tensor contacts = torch::ones({N, 2});
  LossConfig w;
  w.w_slide = 1;
  LossParts at_rest = AvatarPoserLoss(still, target, w, fk, arch, T, contacts);
  EXPECT_NEAR(at_rest.contact.item<double>(), std::log(2.0), 1e-6);  // logit 0: p = 1/2
  EXPECT_NEAR(at_rest.slide.item<double>(), 0, 1e-9);
  // The left knee bends more and more: the left foot slides relative to the head.
  torch::Tensor bending = still.clone();
  for (int64_t n = 0; n < N; ++n) {
    const double a = 0.05 * static_cast<double>(n % T);
    torch::Tensor k = bending.narrow(0, n, 1).narrow(1, 6 * smpl::kLeftKnee, 6);
    k.copy_(torch::tensor({1.0, 0.0, 0.0, 0.0, std::cos(a), std::sin(a)}).view({1, 6}));
  }
  LossParts sliding = AvatarPoserLoss(bending, target, w, fk, arch, T, contacts);
  EXPECT_GT(sliding.slide.item<double>(), 1e-3);
  // Where the ground truth's foot does not stand, its sliding is not counted.
  torch::Tensor left_lifted = contacts.clone();
  left_lifted.select(1, 0).fill_(0);
  EXPECT_NEAR(AvatarPoserLoss(bending, target, w, fk, arch, T, left_lifted).slide.item<double>(), 0,
              1e-9);
  // Confident right logits lower the cross-entropy.
  torch::Tensor sure = still.clone();
  sure.narrow(1, arch.foot_contact_column(), 2).fill_(8);
  EXPECT_LT(AvatarPoserLoss(sure, target, w, fk, arch, T, contacts).contact.item<double>(), 1e-3);
  EXPECT_THROW(AvatarPoserLoss(still, target, w, fk, arch, T), Error);  // contacts needed
  EXPECT_FALSE(AvatarPoserLoss(target, target, w, fk, ModelArch{}, T).contact.defined());
}

TEST(TrainModel, TorchFkMatchesCoreFk) {
  std::mt19937 gen(5);
  std::normal_distribution<double> nd(0.0, 0.8);
  const int N = 16, J = smpl::kNumJoints;
  std::vector<Mat3> R(N * J);
  std::vector<double> sixd(N * J * 6);
  for (int i = 0; i < N * J; ++i) {
    // A non-orthonormal 6D input exercises the Gram-Schmidt of both sides.
    for (int k = 0; k < 6; ++k) sixd[i * 6 + k] = nd(gen) + (k == 0 || k == 4 ? 1.0 : 0.0);
    R[i] = SixDToMatrix(Vec6(Eigen::Map<const Vec6>(&sixd[i * 6])));
  }
  std::vector<Vec3> pos(N * J), zero(N, Vec3::Zero());
  ForwardKinematics(Smpl22(), R.data(), zero.data(), N, nullptr, pos.data());
  TorchFk fk(torch::kCPU);
  torch::Tensor d = torch::from_blob(sixd.data(), {N, J, 6}, torch::kDouble).clone();
  for (auto dtype : {torch::kDouble, torch::kFloat}) {
    torch::Tensor Rt = SixDToMatrixTorch(d.to(dtype));
    torch::Tensor p = fk.Positions(Rt).to(torch::kDouble).contiguous();
    double max_err = 0, max_rot_err = 0;
    for (int i = 0; i < N * J; ++i) {
      for (int a = 0; a < 3; ++a) {
        max_err = std::max(max_err, std::abs(p.data_ptr<double>()[i * 3 + a] - pos[i][a]));
        for (int b2 = 0; b2 < 3; ++b2)
          max_rot_err = std::max(
              max_rot_err,
              std::abs(Rt.to(torch::kDouble)[i / J][i % J][a][b2].item<double>() - R[i](a, b2)));
      }
    }
    EXPECT_LT(max_err, dtype == torch::kDouble ? 1e-12 : 1e-5) << "positions";
    EXPECT_LT(max_rot_err, dtype == torch::kDouble ? 1e-12 : 1e-5) << "6D -> matrix";
  }
}

TEST(TrainModel, LastFrameFastPathIsExact) {
  torch::manual_seed(1);
  AvatarPoserNet net(SmallModel(Variant::kPaper));
  net->eval();
  torch::Tensor x = torch::randn({3, 12, 54});
  torch::NoGradGuard ng;
  EXPECT_TRUE(torch::allclose(net->forward(x), net->ForwardFull(x), 1e-5, 1e-5));
}

TEST(TrainModel, OneWindowCallsLeaveTheWeightsAlone) {
  // Regression: with one-row products the fast linear path accumulated into the bias.
  torch::manual_seed(2);
  AvatarPoserNet net(SmallModel(Variant::kPaper));
  net->eval();
  torch::NoGradGuard ng;
  torch::Tensor x = torch::randn({1, 12, 54});
  const torch::Tensor first = net->ForwardLast(x).clone();
  EXPECT_TRUE(torch::equal(net->ForwardLast(x), first));
}

TEST(TrainModel, StreamingIsCausalAndPerFrame) {
  torch::manual_seed(2);
  AvatarPoserNet net(SmallModel(Variant::kStreaming));
  net->eval();
  torch::NoGradGuard ng;
  torch::Tensor x = torch::randn({2, 12, 54});
  torch::Tensor y = net->forward(x);
  ASSERT_EQ(y.sizes().vec(), (std::vector<int64_t>{2, 12, 132}));
  // Changing frames after t leaves outputs up to t unchanged; the output at t equals the last
  // frame of the window [0..t].
  torch::Tensor x2 = x.clone();
  x2.narrow(1, 7, 5).normal_();
  torch::Tensor y2 = net->forward(x2);
  EXPECT_TRUE(torch::allclose(y.narrow(1, 0, 7), y2.narrow(1, 0, 7), 1e-5, 1e-5));
  EXPECT_FALSE(torch::allclose(y.narrow(1, 7, 5), y2.narrow(1, 7, 5), 1e-3, 1e-3));
  torch::Tensor last6 = net->ForwardLast(x.narrow(1, 0, 7));
  EXPECT_TRUE(torch::allclose(last6, y.select(1, 6), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(net->ForwardLast(x), y.select(1, 11), 1e-5, 1e-5));
}

TEST(TrainModel, SyntheticFeaturesFollowTheLayout) {
  SyntheticWindowSource src(2, 50, 9);
  std::vector<float> f(4 * 54), t(4 * 132);
  src.Sample(0, 1, 4, f.data(), t.data());
  for (int fr = 0; fr < 4; ++fr) {
    const float* r = &f[fr * 54];
    for (int k = 0; k < 3; ++k) {  // unit columns of the global rotations
      EXPECT_NEAR(std::hypot(r[6 * k], r[6 * k + 1], r[6 * k + 2]), 1.0, 1e-5);
      EXPECT_NEAR(std::hypot(r[6 * k + 3], r[6 * k + 4], r[6 * k + 5]), 1.0, 1e-5);
    }
    if (fr > 0) {  // velocity = p_t - p_{t-1}
      for (int i = 0; i < 9; ++i)
        EXPECT_NEAR(r[45 + i], r[36 + i] - f[(fr - 1) * 54 + 36 + i], 1e-5);
    }
  }
  SyntheticWindowSource p(2, 50, 9, true);
  EXPECT_EQ(p.feature_dim(), 72);
}

TEST(TrainLoop, LossDropsOnSyntheticData) {
  const fs::path dir = RunDir("drop");
  TrainConfig c = SmallRun(dir.string(), Variant::kPaper, 300);
  std::unique_ptr<WindowSource> train, val;
  OpenWindowSources(c, &train, &val);
  TrainSummary s;
  ASSERT_EQ(RunTraining(c, *train, val.get(), &s), 0);
  std::cout << "paper loss " << s.first_loss << " -> " << s.last_loss << ", val MPJPE "
            << s.val_mpjpe_cm << " cm, MPJRE " << s.val_mpjre_deg << " deg\n";
  EXPECT_LT(s.last_loss, 0.6 * s.first_loss);
  EXPECT_GT(s.val_mpjpe_cm, 0);
  EXPECT_LT(s.val_mpjpe_cm, 30);
  EXPECT_TRUE(fs::exists(dir / "model.safetensors"));
  EXPECT_TRUE(fs::exists(dir / "checkpoint" / "model.pt"));
  // The CSV log has a header and 300 / 20 rows.
  std::ifstream log(dir / "log.csv");
  std::string line;
  int rows = 0;
  std::getline(log, line);
  EXPECT_EQ(
      line,
      "iteration,wall_s,loss,loss_ori,loss_rot,loss_fk,lr,val_mpjpe_cm,val_mpjre_deg,world_size,"
      "loss_contact,loss_slide,val_contact_accuracy");
  while (std::getline(log, line)) ++rows;
  EXPECT_EQ(rows, 15);
  fs::remove_all(dir);
}

TEST(TrainLoop, StreamingVariantTrains) {
  const fs::path dir = RunDir("stream");
  TrainConfig c = SmallRun(dir.string(), Variant::kStreaming, 150);
  std::unique_ptr<WindowSource> train, val;
  OpenWindowSources(c, &train, &val);
  TrainSummary s;
  RunTraining(c, *train, val.get(), &s);
  std::cout << "streaming loss " << s.first_loss << " -> " << s.last_loss << "\n";
  EXPECT_LT(s.last_loss, 0.7 * s.first_loss);
  SafeTensors st = SafeTensors::Load((dir / "model.safetensors").string());
  EXPECT_EQ(st.Meta("variant"), "streaming");
  fs::remove_all(dir);
}

// The baselines and ablations train (the loss falls) and export files the runtime loads.
void TrainsAndLoads(const std::string& name, Variant variant,
                    const std::function<void(TrainConfig*)>& change) {
  const fs::path dir = RunDir(name);
  TrainConfig c = SmallRun(dir.string(), variant, 150);
  change(&c);
  std::unique_ptr<WindowSource> train, val;
  OpenWindowSources(c, &train, &val);
  TrainSummary s;
  RunTraining(c, *train, val.get(), &s);
  std::cout << name << " loss " << s.first_loss << " -> " << s.last_loss << "\n";
  EXPECT_LT(s.last_loss, 0.7 * s.first_loss) << name;
  const PoseNetwork net = PoseNetwork::Load((dir / "model.safetensors").string());
  EXPECT_EQ(net.config().variant, variant);
  EXPECT_EQ(net.output_dim(), c.model.output_dim());
  EXPECT_EQ(net.config().stabilizer, c.model.stabilizer);
  fs::remove_all(dir);
}

TEST(TrainLoop, GruBaselineTrains) {
  TrainsAndLoads("gru", Variant::kGru, [](TrainConfig*) {});
}
TEST(TrainLoop, VaeBaselineTrains) {
  TrainsAndLoads("vae", Variant::kVae, [](TrainConfig* c) { c->model.latent_dim = 8; });
}
TEST(TrainLoop, NoStabilizerAblationTrains) {
  TrainsAndLoads("nostab", Variant::kPaper, [](TrainConfig* c) { c->model.stabilizer = false; });
}
TEST(TrainLoop, FootContactModelTrains) {
  TrainsAndLoads("contacts", Variant::kStreaming, [](TrainConfig* c) {
    c->model.foot_contacts = true;
    c->loss.w_slide = 1;
  });
  EXPECT_THROW(TrainConfig::FromJson("{}", {"loss.w_slide=1"}), Error);  // needs foot_contacts
  EXPECT_THROW(TrainConfig::FromJson("{}", {"model.foot_contacts=true", "loss.w_contact=-1"}),
               Error);
}
TEST(TrainLoop, PelvisRegressionAblationTrains) {
  TrainsAndLoads("pelvis", Variant::kPaper,
                 [](TrainConfig* c) { c->model.predict_translation = true; });
}

std::map<std::string, std::vector<float>> AllTensors(const fs::path& file) {
  SafeTensors st = SafeTensors::Load(file.string());
  std::map<std::string, std::vector<float>> m;
  for (const std::string& n : st.Names()) m[n] = st.Floats(n);
  return m;
}

TEST(TrainLoop, ResumeFromCheckpointIsExact) {
  const fs::path a = RunDir("resume_a"), b = RunDir("resume_b");
  TrainConfig ca = SmallRun(a.string(), Variant::kPaper, 24);
  ca.run.checkpoint_every = 8;
  ca.run.val_every = 12;
  std::unique_ptr<WindowSource> train, val;
  OpenWindowSources(ca, &train, &val);
  TrainSummary sa;
  RunTraining(ca, *train, val.get(), &sa);

  TrainConfig cb = ca;
  cb.run.out_dir = b.string();
  cb.train.iterations = 16;
  OpenWindowSources(cb, &train, &val);
  RunTraining(cb, *train, val.get());
  cb.train.iterations = 24;
  OpenWindowSources(cb, &train, &val);  // fresh sources: the state comes from the checkpoint
  TrainSummary sb;
  RunTraining(cb, *train, val.get(), &sb);
  EXPECT_EQ(sb.start_iteration, 16);
  EXPECT_EQ(sa.last_loss, sb.last_loss);
  EXPECT_EQ(sa.val_mpjpe_cm, sb.val_mpjpe_cm);
  auto ta = AllTensors(a / "model.safetensors"), tb = AllTensors(b / "model.safetensors");
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, v] : ta) EXPECT_EQ(v, tb[name]) << name;
  fs::remove_all(a);
  fs::remove_all(b);
}

// train.init_from: a run of 0 iterations exports exactly the weights it started from; one that
// trains on moves away from them; a file of another architecture is an error naming the option.
TEST(TrainLoop, InitFromStartsFromTheGivenWeights) {
  const fs::path first = RunDir("init_a"), second = RunDir("init_b"), third = RunDir("init_c");
  std::unique_ptr<WindowSource> train, val;
  TrainConfig a = SmallRun(first.string(), Variant::kPaper, 6);
  OpenWindowSources(a, &train, &val);
  RunTraining(a, *train, val.get());
  const fs::path init = first / "model.safetensors";
  TrainConfig b = SmallRun(second.string(), Variant::kPaper, 0);
  b.run.seed = 99;  // another random initialisation, overwritten by init_from
  b.train.init_from = init.string();
  OpenWindowSources(b, &train, &val);
  RunTraining(b, *train, val.get());
  const auto want = AllTensors(init), got = AllTensors(second / "model.safetensors");
  ASSERT_EQ(want.size(), got.size());
  for (const auto& [name, v] : want) EXPECT_EQ(v, got.at(name)) << name;
  TrainConfig c = SmallRun(third.string(), Variant::kStreaming, 0);
  c.model.d_model *= 2;
  c.train.init_from = init.string();
  OpenWindowSources(c, &train, &val);
  try {
    RunTraining(c, *train, val.get());
    ADD_FAILURE() << "a file of another architecture was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("train.init_from"), std::string::npos) << e.what();
  }
  // A four-input network from a three-input one: the embedding's columns move to where the
  // three trackers' features lie in the four-tracker layout, the pelvis tracker's start at zero,
  // and every other tensor is the three-input network's.
  const fs::path fourth = RunDir("init_d");
  TrainConfig widened = SmallRun(fourth.string(), Variant::kPaper, 0);
  widened.model.input_dim = FeatureDim(4);
  widened.data.synthetic_pelvis = true;
  widened.train.init_from = init.string();
  OpenWindowSources(widened, &train, &val);
  RunTraining(widened, *train, val.get());
  const auto four = AllTensors(fourth / "model.safetensors");
  ASSERT_EQ(four.size(), want.size());
  for (const auto& [name, v] : want) {
    if (name != "linear_embedding.weight") {
      EXPECT_EQ(v, four.at(name)) << name;
      continue;
    }
    const std::vector<float>& w4 = four.at(name);
    const std::size_t rows = v.size() / FeatureDim(3);
    ASSERT_EQ(w4.size(), rows * FeatureDim(4));
    std::vector<bool> used(FeatureDim(4), false);
    for (std::size_t r = 0; r < rows; ++r)
      for (int k = 0; k < FeatureDim(3); ++k) {
        const int col = FeatureColumnWithMoreTrackers(k, 3, 4);
        used[col] = true;
        ASSERT_EQ(w4[r * FeatureDim(4) + col], v[r * FeatureDim(3) + k]) << r << " " << k;
      }
    for (std::size_t r = 0; r < rows; ++r)
      for (int col = 0; col < FeatureDim(4); ++col)
        if (!used[col]) {
          ASSERT_EQ(w4[r * FeatureDim(4) + col], 0.0f) << r << " " << col;
        }
  }
  fs::remove_all(fourth);
  // A network with foot contacts from one without: every tensor of the file, and the new head.
  const fs::path fifth = RunDir("init_e");
  TrainConfig contacts = SmallRun(fifth.string(), Variant::kPaper, 0);
  contacts.model.foot_contacts = true;
  contacts.train.init_from = init.string();
  OpenWindowSources(contacts, &train, &val);
  RunTraining(contacts, *train, val.get());
  const auto with_contacts = AllTensors(fifth / "model.safetensors");
  ASSERT_EQ(with_contacts.size(), want.size() + 4);
  for (const auto& [name, v] : want) EXPECT_EQ(v, with_contacts.at(name)) << name;
  EXPECT_EQ(with_contacts.count("foot_contact_decoder.2.weight"), 1u);
  fs::remove_all(fifth);
  // train.trainable: three steps teach the new head alone; the pose network stays the file's.
  contacts.train.iterations = 3;
  contacts.train.trainable = {"foot_contact_decoder."};
  RunTraining(contacts, *train, val.get());
  const auto head_only = AllTensors(fifth / "model.safetensors");
  for (const auto& [name, v] : want) EXPECT_EQ(v, head_only.at(name)) << name;
  EXPECT_NE(head_only.at("foot_contact_decoder.2.weight"),
            with_contacts.at("foot_contact_decoder.2.weight"));
  fs::remove_all(fifth);
  contacts.train.trainable = {"no_such_layer."};
  EXPECT_THROW(RunTraining(contacts, *train, val.get()), Error);
  fs::remove_all(fifth);
  EXPECT_EQ(TrainConfig::FromJson("{}", {"train.init_from=x.safetensors"}).train.init_from,
            "x.safetensors");
  EXPECT_FALSE(TrainConfig::FromJson("{}").data.mirror);
  EXPECT_TRUE(TrainConfig::FromJson("{}", {"data.mirror=true"}).data.mirror);
  for (const fs::path& d : {first, second, third}) fs::remove_all(d);
}

// train.average_from: the exported model is the mean of the weights after each step from that
// iteration on (here after steps 11 and 12), the average survives a resume, and export of the
// checkpoint gives the same average.
TEST(TrainLoop, WeightAverageIsTheMeanOfTheLastStepsAndResumes) {
  const fs::path plain = RunDir("avg_plain"), avg = RunDir("avg"), split = RunDir("avg_split");
  std::unique_ptr<WindowSource> train, val;
  auto run = [&](const fs::path& dir, int iterations, int average_from) {
    TrainConfig c = SmallRun(dir.string(), Variant::kPaper, iterations);
    c.run.checkpoint_every = 4;
    c.train.average_from = average_from;
    OpenWindowSources(c, &train, &val);
    RunTraining(c, *train, val.get());
    return AllTensors(dir / "model.safetensors");
  };
  const auto w11 = run(plain, 11, -1), w12 = run(plain, 12, -1);
  const auto mean = run(avg, 12, 10);
  ASSERT_EQ(mean.size(), w12.size());
  double max_err = 0, max_step = 0;
  for (const auto& [name, v] : mean) {
    const std::vector<float>& a = w11.at(name);
    const std::vector<float>& b = w12.at(name);
    for (std::size_t i = 0; i < v.size(); ++i) {
      max_err = std::max(max_err, std::abs(double(v[i]) - 0.5 * (double(a[i]) + b[i])));
      max_step = std::max(max_step, std::abs(double(a[i]) - b[i]));
    }
  }
  EXPECT_GT(max_step, 1e-4);  // the two steps differ, so the test can tell
  EXPECT_LT(max_err, 1e-6);
  // Stopped after step 11 (one step averaged) and resumed: the same average.
  run(split, 11, 10);
  const auto resumed = run(split, 12, 10);
  for (const auto& [name, v] : mean) EXPECT_EQ(v, resumed.at(name)) << name;
  const fs::path exported = split / "exported.safetensors";
  ExportCheckpoint((split / "checkpoint").string(), exported.string(), false);
  const auto from_checkpoint = AllTensors(exported);
  for (const auto& [name, v] : mean) EXPECT_EQ(v, from_checkpoint.at(name)) << name;
  // A checkpoint whose average file is lost is an error that says so.
  fs::remove(split / "checkpoint" / "average.pt");
  try {
    ExportCheckpoint((split / "checkpoint").string(), exported.string(), false);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("average.pt is missing"), std::string::npos) << e.what();
  }
  for (const fs::path& d : {plain, avg, split}) fs::remove_all(d);
}

// A plain C++ forward of the paper variant from the exported weights, as the runtime will do.
std::vector<double> ReferenceForward(const SafeTensors& st, const ModelConfig& m, const float* x,
                                     int T) {
  const int D = m.d_model, H = m.heads, hd = D / H;
  auto W = [&](const std::string& n) { return st.Floats(n); };
  auto linear = [&](const std::vector<double>& in, int rows, int k, const std::string& name) {
    const auto w = W(name + ".weight"), b = W(name + ".bias");
    const int n = static_cast<int>(b.size());
    std::vector<double> out(rows * n);
    for (int r = 0; r < rows; ++r)
      for (int o = 0; o < n; ++o) {
        double s = b[o];
        for (int i = 0; i < k; ++i) s += in[r * k + i] * w[o * k + i];
        out[r * n + o] = s;
      }
    return out;
  };
  auto layer_norm = [&](std::vector<double>& v, int rows, const std::string& name) {
    const auto g = W(name + ".weight"), b = W(name + ".bias");
    for (int r = 0; r < rows; ++r) {
      double mean = 0, var = 0;
      for (int i = 0; i < D; ++i) mean += v[r * D + i] / D;
      for (int i = 0; i < D; ++i) var += (v[r * D + i] - mean) * (v[r * D + i] - mean) / D;
      for (int i = 0; i < D; ++i)
        v[r * D + i] = (v[r * D + i] - mean) / std::sqrt(var + 1e-5) * g[i] + b[i];
    }
  };
  std::vector<double> h =
      linear(std::vector<double>(x, x + T * m.input_dim), T, m.input_dim, "linear_embedding");
  for (int l = 0; l < m.layers; ++l) {
    const std::string p = "transformer_encoder.layers." + std::to_string(l) + ".";
    const auto wi = W(p + "self_attn.in_proj_weight"), bi = W(p + "self_attn.in_proj_bias");
    std::vector<double> qkv(T * 3 * D);
    for (int t = 0; t < T; ++t)
      for (int o = 0; o < 3 * D; ++o) {
        double s = bi[o];
        for (int i = 0; i < D; ++i) s += h[t * D + i] * wi[o * D + i];
        qkv[t * 3 * D + o] = s;
      }
    std::vector<double> att(T * D, 0.0);
    for (int hh = 0; hh < H; ++hh)
      for (int t = 0; t < T; ++t) {
        std::vector<double> s(T);
        double mx = -1e300;
        for (int u = 0; u < T; ++u) {
          double d = 0;
          for (int i = 0; i < hd; ++i)
            d += qkv[t * 3 * D + hh * hd + i] * qkv[u * 3 * D + D + hh * hd + i];
          s[u] = d / std::sqrt(double(hd));
          mx = std::max(mx, s[u]);
        }
        double z = 0;
        for (double& e : s) z += (e = std::exp(e - mx));
        for (int u = 0; u < T; ++u)
          for (int i = 0; i < hd; ++i)
            att[t * D + hh * hd + i] += s[u] / z * qkv[u * 3 * D + 2 * D + hh * hd + i];
      }
    std::vector<double> o = linear(att, T, D, p + "self_attn.out_proj");
    for (int i = 0; i < T * D; ++i) h[i] += o[i];
    layer_norm(h, T, p + "norm1");
    std::vector<double> f = linear(h, T, D, p + "linear1");
    for (double& e : f) e = std::max(e, 0.0);
    f = linear(f, T, m.ff, p + "linear2");
    for (int i = 0; i < T * D; ++i) h[i] += f[i];
    layer_norm(h, T, p + "norm2");
  }
  std::vector<double> last(h.end() - D, h.end());
  auto mlp = [&](const std::string& n, int hidden) {
    std::vector<double> a = linear(last, 1, D, n + ".0");
    for (double& e : a) e = std::max(e, 0.0);
    return linear(a, 1, hidden, n + ".2");
  };
  std::vector<double> out = mlp("stabilizer", m.stabilizer_hidden);
  std::vector<double> pose = mlp("joint_rotation_decoder", m.decoder_hidden);
  out.insert(out.end(), pose.begin(), pose.end());
  return out;
}

TEST(TrainExport, SafetensorsReproducesParametersAndOutputs) {
  const fs::path dir = RunDir("export");
  TrainConfig c = SmallRun(dir.string(), Variant::kPaper, 10);
  std::unique_ptr<WindowSource> train, val;
  OpenWindowSources(c, &train, &val);
  RunTraining(c, *train, val.get());
  // Export from the checkpoint (F32 and F16) and compare with the checkpoint's model.
  const fs::path f32 = dir / "export32.safetensors", f16 = dir / "export16.safetensors";
  ExportCheckpoint((dir / "checkpoint").string(), f32.string(), false);
  ExportCheckpoint((dir / "checkpoint").string(), f16.string(), true);
  AvatarPoserNet ref(c.model);
  torch::load(ref, (dir / "checkpoint" / "model.pt").string());
  SafeTensors st = SafeTensors::Load(f32.string());
  SafeTensors st16 = SafeTensors::Load(f16.string());
  EXPECT_EQ(st.Meta("format"), "avatarposer");
  EXPECT_EQ(st.Meta("iteration"), "10");
  EXPECT_EQ(TrainConfig::FromJson(st.Meta("config")).model.d_model, 32);
  for (const auto& p : ref->named_parameters()) {
    torch::Tensor t = p.value().detach().contiguous();
    const auto v = st.Floats(p.key(), t.sizes().vec());
    const auto h = st16.Floats(p.key(), t.sizes().vec());
    ASSERT_EQ(v.size(), static_cast<size_t>(t.numel()));
    for (size_t i = 0; i < v.size(); ++i) {
      ASSERT_EQ(v[i], t.data_ptr<float>()[i]) << p.key();
      ASSERT_NEAR(h[i], v[i], 1e-3 * std::abs(v[i]) + 1e-7) << p.key();
    }
  }
  // A fresh model loaded from the file gives the same outputs; so does the plain C++ forward.
  AvatarPoserNet loaded(c.model);
  LoadSafetensors(loaded, f32.string());
  ref->eval();
  loaded->eval();
  torch::NoGradGuard ng;
  torch::Tensor x = torch::randn({2, 12, 54});
  torch::Tensor y_ref = ref->forward(x), y = loaded->forward(x);
  EXPECT_TRUE(torch::equal(y_ref, y));
  for (int b = 0; b < 2; ++b) {
    torch::Tensor xb = x[b].contiguous();
    std::vector<double> r = ReferenceForward(st, c.model, xb.data_ptr<float>(), 12);
    ASSERT_EQ(r.size(), 132u);
    for (int i = 0; i < 132; ++i) EXPECT_NEAR(r[i], y[b][i].item<float>(), 2e-4) << b << "," << i;
  }
  fs::remove_all(dir);
}

TEST(TrainConfigJson, DefaultsOverridesAndErrors) {
  TrainConfig c =
      TrainConfig::FromJson(R"({"model": {"variant": "streaming"}, "loss": {"w_ori": 0.02}})",
                            {"train.batch=64", "run.device=cpu"});
  EXPECT_EQ(c.model.variant, Variant::kStreaming);
  EXPECT_DOUBLE_EQ(c.loss.w_ori, 0.02);
  EXPECT_EQ(c.train.batch, 64);
  EXPECT_EQ(c.run.device, "cpu");
  EXPECT_EQ(c.model.d_model, 256);
  // Round trip through ToJson.
  TrainConfig d = TrainConfig::FromJson(c.ToJson());
  EXPECT_EQ(d.ToJson(), c.ToJson());
  EXPECT_THROW(TrainConfig::FromJson(R"({"model": {"dmodel": 3}})"), Error);
  EXPECT_THROW(TrainConfig::FromJson(R"({"model": {"d_model": "big"}})"), Error);
  EXPECT_THROW(TrainConfig::FromJson("{}", {"train.batch"}), Error);
  // Found by fuzz_train_config: a --set value that is not UTF-8 escaped as nlohmann's
  // type_error (an "internal error"); integers beyond the field's type wrapped.
  EXPECT_THROW(TrainConfig::FromJson("{}", {"data.speed_min=0.\x93x"}), Error);
  EXPECT_THROW(TrainConfig::FromJson("{}", {"data.train=\xff.apds"}), Error);
  EXPECT_THROW(TrainConfig::FromJson(R"({"model": {"layers": 4294967299}})"), Error);
  EXPECT_THROW(TrainConfig::FromJson("{}", {"train.batch=-4294967232"}), Error);
  EXPECT_THROW(TrainConfig::FromJson(R"({"model": {"variant": "lstm"}})"), Error);
  EXPECT_THROW(TrainConfig::FromJson(R"({"model": {"heads": 7}})"), Error);
  EXPECT_THROW(TrainConfig::FromJson(R"({"data": {"twist_deg": -5}})"), Error);
  EXPECT_DOUBLE_EQ(TrainConfig::FromJson("{}", {"data.twist_deg=45"}).data.twist_deg, 45);
  EXPECT_THROW(TrainConfig::FromJson(R"({"data": {"twist_rate_dps": -1}})"), Error);
  EXPECT_DOUBLE_EQ(TrainConfig::FromJson("{}", {"data.twist_rate_dps=120"}).data.twist_rate_dps,
                   120);
  // The speed, body and device augmentations: read, and out-of-range values refused.
  const TrainConfig aug = TrainConfig::FromJson(
      R"({"data": {"speed_min": 0.8, "speed_max": 1.5, "stature_min_m": 1.5,
          "stature_max_m": 1.95, "limb_ratio": 0.05, "offset_cm": 3, "offset_deg": 10,
          "noise_cm": 0.5, "noise_deg": 1, "dropout": 0.1, "dropout_frames": 30}})");
  EXPECT_DOUBLE_EQ(aug.data.speed_max, 1.5);
  EXPECT_DOUBLE_EQ(aug.data.stature_min_m, 1.5);
  EXPECT_EQ(aug.data.dropout_frames, 30);
  EXPECT_EQ(TrainConfig::FromJson(aug.ToJson()).ToJson(), aug.ToJson());
  for (const char* bad : {R"({"data": {"speed_min": 2, "speed_max": 1}})",
                          R"({"data": {"speed_min": 0}})", R"({"data": {"stature_min_m": 1.5}})",
                          R"({"data": {"stature_min_m": 0.5, "stature_max_m": 1.9}})",
                          R"({"data": {"limb_ratio": -0.1}})", R"({"data": {"offset_cm": 50}})",
                          R"({"data": {"noise_deg": -1}})", R"({"data": {"dropout": 1.5}})"})
    EXPECT_THROW(TrainConfig::FromJson(bad), Error) << bad;
  EXPECT_EQ(TrainConfig::FromJson("{}").train.average_from, -1);
  EXPECT_EQ(TrainConfig::FromJson("{}", {"train.average_from=9000"}).train.average_from, 9000);
  EXPECT_THROW(TrainConfig::FromJson(R"({"train": {"average_from": -2}})"), Error);
  // The shipped configs parse; the paper one has the paper's loss weights and schedule.
  TrainConfig paper =
      TrainConfig::FromFile(std::string(AP_SOURCE_DIR) + "/configs/avatarposer-paper.json");
  EXPECT_EQ(paper.model.variant, Variant::kPaper);
  EXPECT_DOUBLE_EQ(paper.loss.w_ori, 0.05);
  EXPECT_EQ(paper.train.lr_step, 20000);
  TrainConfig stream =
      TrainConfig::FromFile(std::string(AP_SOURCE_DIR) + "/configs/avatarposer-streaming.json");
  EXPECT_EQ(stream.model.variant, Variant::kStreaming);
  // Without a registered loader a dataset path is a clear error.
  TrainConfig real;
  real.data.train = "some/dataset";
  std::unique_ptr<WindowSource> t, v;
  if (!HasDatasetLoader()) {
    EXPECT_THROW(OpenWindowSources(real, &t, &v), Error);
  }
}

}  // namespace
}  // namespace ap
