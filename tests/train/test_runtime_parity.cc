// The plain C++ runtime network (runtime/network.h) against the libtorch model it was exported
// from: small and default-size models with random weights, every variant (paper, streaming, the
// GRU and VAE-HMD baselines, the no-Stabilizer and pelvis-regression ablations), full 40-frame
// and growing windows, streams (exact-window and per-layer cache) and the F16 export. Inputs are
// real feature windows from data/prepared/p1-test.apds when present, else synthetic.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "../file_fixtures.h"
#include "../model_fixtures.h"
#include "core/skeleton.h"
#include "offline/dataset.h"
#include "offline/train/model.h"
#include "offline/train/trainer.h"
#include "runtime/network.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

namespace fs = std::filesystem;

ModelConfig Small(Variant variant) {
  ModelConfig m = test::WithArch<ModelConfig>(test::SmallArch(variant));
  // A decoder width unlike d_model's and the Stabilizer's, so that an exported or loaded head of
  // the wrong width cannot pass for the right one.
  m.decoder_hidden = 48;
  return m;
}

ModelConfig Default(Variant variant) {
  ModelConfig m;
  m.variant = variant;
  return m;
}

// `frames` consecutive frames of 54 features [frames, 54]: real ones when the prepared test set
// exists, else random numbers of a similar size.
torch::Tensor Features(int frames) {
  const std::string path = std::string(AP_SOURCE_DIR) + "/data/prepared/p1-test.apds";
  if (fs::exists(path)) {
    auto ds = Dataset::Load(path);
    if (ds->feature_dim() == 54)
      for (std::size_t i = 0; i < ds->size(); ++i) {
        const SequenceView& s = (*ds)[i];
        if (s.frames >= static_cast<std::size_t>(frames) + 100)
          std::printf("inputs: %s, sequence %s\n", path.c_str(), s.name.c_str());
        return torch::from_blob(const_cast<float*>(s.features) + 100 * 54, {frames, 54},
                                torch::kFloat)
            .clone();
      }
  }
  std::printf("inputs: synthetic (no %s)\n", path.c_str());
  torch::manual_seed(99);
  return torch::randn({frames, 54}) * 0.5;
}

struct Exported {
  AvatarPoserNet net{nullptr};
  std::string f32, f16;
};

Exported Make(const ModelConfig& m, const std::string& name) {
  torch::manual_seed(7);
  Exported e;
  e.net = AvatarPoserNet(m);
  e.net->eval();
  {
    // No parameter keeps its special initial value (zero biases, unit LayerNorm); weight
    // matrices get noise of 20% of their initial spread, so the scale stays that of a network
    // at initialisation (outputs of order 1, as the 6D rotations a trained network outputs).
    torch::NoGradGuard ng;
    for (auto& p : e.net->parameters()) {
      const double sd = p.dim() == 2 ? p.std().item<double>() : 0.0;
      p.add_(torch::randn_like(p) * (sd > 0 ? 0.2 * sd : 0.05));
    }
  }
  TrainConfig cfg;
  cfg.model = m;
  const fs::path dir = fs::path(test::ScratchDir().path());
  e.f32 = (dir / ("ap_parity_" + name + ".safetensors")).string();
  e.f16 = (dir / ("ap_parity_" + name + "_f16.safetensors")).string();
  ExportSafetensors(e.net, cfg, 0, e.f32, false);
  ExportSafetensors(e.net, cfg, 0, e.f16, true);
  return e;
}

// The last frame's outputs of one window [T, 54] by the torch model. Plain torch ops: the
// trainer's fast-GEMM LinearOp writes the product into the bias parameter when a product has a
// single row (b.unsqueeze(0).expand({1, N}).contiguous() aliases the bias), which one-window
// calls hit; batched calls are not affected.
torch::Tensor TorchLast(AvatarPoserNet& net, const torch::Tensor& window) {
  SetFastGemm(false);
  torch::Tensor y = net->ForwardLast(window.unsqueeze(0))[0];
  SetFastGemm(true);
  return y;
}

double MaxAbs(const float* a, const torch::Tensor& b) {
  torch::Tensor t = b.contiguous();
  const float* p = t.data_ptr<float>();
  double m = 0;
  for (int64_t i = 0; i < t.numel(); ++i) m = std::max(m, double(std::abs(a[i] - p[i])));
  return m;
}

// Torch reference of sliding-window causal attention over a whole sequence x [1, N, F]: at
// every layer frame i attends to frames i - W + 1 .. i. Outputs [N, output_dim].
torch::Tensor SlidingReference(AvatarPoserNet& net, const torch::Tensor& x, int W) {
  namespace F = torch::nn::functional;
  const ModelConfig& m = net->config();
  const int64_t N = x.size(1), D = m.d_model, H = m.heads, hd = D / H;
  torch::Tensor i = torch::arange(N).unsqueeze(1), j = torch::arange(N).unsqueeze(0);
  torch::Tensor allowed = (j <= i) & (j > i - W);
  torch::Tensor mask = torch::zeros({N, N}).masked_fill(allowed.logical_not(), -1e30);
  torch::Tensor h = F::linear(x, net->linear_embedding->weight, net->linear_embedding->bias)[0];
  for (size_t l = 0; l < net->transformer_encoder->layers->size(); ++l) {
    auto L = net->transformer_encoder->layers->ptr<EncoderLayerImpl>(l);
    auto& sa = L->self_attn;
    torch::Tensor qkv = F::linear(h, sa->in_proj_weight, sa->in_proj_bias);  // [N, 3D]
    auto heads = [&](int64_t part) {
      return qkv.narrow(1, part * D, D).view({N, H, hd}).permute({1, 0, 2});  // [H, N, hd]
    };
    torch::Tensor s = torch::matmul(heads(0), heads(1).transpose(1, 2)) / std::sqrt(double(hd));
    torch::Tensor o = torch::matmul(torch::softmax(s + mask, -1), heads(2));  // [H, N, hd]
    o = o.permute({1, 0, 2}).reshape({N, D});
    torch::Tensor a = F::linear(o, sa->out_proj->weight, sa->out_proj->bias);
    torch::Tensor h1 = L->norm1(h + a);
    torch::Tensor f = F::linear(torch::relu(F::linear(h1, L->linear1->weight, L->linear1->bias)),
                                L->linear2->weight, L->linear2->bias);
    h = L->norm2(h1 + f);
  }
  auto mlp = [&](Mlp& p) {
    return F::linear(torch::relu(F::linear(h, p->l0->weight, p->l0->bias)), p->l2->weight,
                     p->l2->bias);
  };
  std::vector<torch::Tensor> out = {mlp(net->stabilizer), mlp(net->joint_rotation_decoder)};
  if (m.predict_translation) out.push_back(mlp(net->translation_decoder));
  if (m.foot_contacts) out.push_back(mlp(net->foot_contact_decoder));
  return torch::cat(out, -1);
}

void CheckParity(const ModelConfig& m, const std::string& name) {
  torch::InferenceMode guard;
  Exported e = Make(m, name);
  PoseNetwork rt = PoseNetwork::Load(e.f32);
  PoseNetwork rt16 = PoseNetwork::Load(e.f16);
  ASSERT_EQ(rt.config().window, m.window);
  ASSERT_EQ(rt.config().causal(), m.causal());
  long long exported = 0;  // the VAE's posterior encoder is for training only
  for (const auto& p : e.net->named_parameters())
    if (p.key().rfind("posterior_encoder.", 0) != 0) exported += p.value().numel();
  EXPECT_EQ(rt.ParameterCount(), exported);
  ASSERT_EQ(rt.output_dim(), m.output_dim());
  const int W = m.window, N = 2 * W + 20;
  torch::Tensor x = Features(N);  // [N, 54]
  const float* xp = x.data_ptr<float>();
  float out[PoseNetwork::kMaxOutputDim];

  // Full windows ending at frames W-1 .. N-1, one torch batch.
  std::vector<torch::Tensor> wins;
  for (int t = W - 1; t < N; ++t) wins.push_back(x.narrow(0, t + 1 - W, W));
  torch::Tensor want_full = e.net->ForwardLast(torch::stack(wins));  // [N - W + 1, 132]
  torch::Tensor want_full_slow = e.net->ForwardFull(torch::stack(wins));
  double worst = 0, worst16 = 0;
  const double scale = want_full.abs().max().item<double>();
  for (int t = W - 1; t < N; ++t) {
    rt.Forward(xp + (t + 1 - W) * 54, W, out);
    worst = std::max(worst, MaxAbs(out, want_full[t - W + 1]));
    if (!m.all_frames()) worst = std::max(worst, MaxAbs(out, want_full_slow[t - W + 1]));
    rt16.Forward(xp + (t + 1 - W) * 54, W, out);
    // Without the Stabilizer the pelvis orientation (outputs 0..5) is a product of five
    // predicted rotations through Gram-Schmidt, which amplifies the F16 rounding of each (up to
    // 2e-2 on random inputs); the network's own outputs are held to the usual bound.
    const int first = m.stabilizer ? 0 : 6;
    worst16 = std::max(worst16, MaxAbs(out + first, want_full[t - W + 1].narrow(
                                                        0, first, m.output_dim() - first)));
  }
  EXPECT_LT(worst, 1e-4) << name << ": full windows";
  EXPECT_LT(worst16, 1e-3) << name << ": F16 weights, full windows";
  std::printf(
      "%s: full windows max |runtime - torch| = %.3g, F16 export %.3g (max |output| %.3g)\n",
      name.c_str(), worst, worst16, scale);

  // Growing windows 1 .. W-1 (the first frames of a stream).
  worst = 0;
  for (int T = 1; T < W; ++T) {
    torch::Tensor want = TorchLast(e.net, x.narrow(0, 0, T));
    rt.Forward(xp, T, out);
    worst = std::max(worst, MaxAbs(out, want));
  }
  EXPECT_LT(worst, 1e-4) << name << ": growing windows";
  std::printf("%s: growing windows max |runtime - torch| = %.3g\n", name.c_str(), worst);

  // Exact-window stream: frame t equals Forward on frames max(0, t-W+1)..t (and torch).
  {
    PoseNetwork::Stream s = rt.NewStream(StreamMode::kExactWindow);
    double vs_forward = 0, vs_torch = 0;
    float fw[PoseNetwork::kMaxOutputDim];
    for (int t = 0; t < N; ++t) {
      s.Push(xp + t * 54, out);
      const int T = std::min(t + 1, W);
      rt.Forward(xp + (t + 1 - T) * 54, T, fw);
      for (int i = 0; i < m.output_dim(); ++i)
        vs_forward = std::max(vs_forward, double(std::abs(out[i] - fw[i])));
      if (t >= W - 1) vs_torch = std::max(vs_torch, MaxAbs(out, want_full[t - W + 1]));
    }
    EXPECT_LT(vs_forward, 1e-5) << name << ": exact stream vs Forward";
    EXPECT_LT(vs_torch, 1e-4) << name << ": exact stream vs torch";
    std::printf("%s: exact-window stream vs Forward %.3g, vs torch %.3g\n", name.c_str(),
                vs_forward, vs_torch);
  }

  // Streaming variant, per-layer cache: torch's sliding-window reference at every frame; the
  // reference itself equals the trainer's all-frames forward on the first W frames.
  if (m.causal()) {
    torch::Tensor ref = SlidingReference(e.net, x.unsqueeze(0), W);           // [N, 132]
    torch::Tensor first = e.net->forward(x.narrow(0, 0, W).unsqueeze(0))[0];  // [W, 132]
    EXPECT_LT((ref.narrow(0, 0, W) - first).abs().max().item<double>(), 1e-4);
    PoseNetwork::Stream s = rt.NewStream();
    ASSERT_EQ(s.mode(), StreamMode::kLayerCache);
    double d = 0;
    for (int t = 0; t < N; ++t) {
      s.Push(xp + t * 54, out);
      d = std::max(d, MaxAbs(out, ref[t]));
    }
    EXPECT_LT(d, 1e-4) << name << ": layer-cache stream vs torch sliding-window reference";
    std::printf("%s: layer-cache stream vs torch sliding-window reference %.3g\n", name.c_str(), d);
  }
}

TEST(RuntimeParity, SmallPaper) { CheckParity(Small(Variant::kPaper), "small_paper"); }
TEST(RuntimeParity, SmallStreaming) { CheckParity(Small(Variant::kStreaming), "small_streaming"); }
TEST(RuntimeParity, DefaultPaper) { CheckParity(Default(Variant::kPaper), "default_paper"); }
TEST(RuntimeParity, DefaultStreaming) {
  CheckParity(Default(Variant::kStreaming), "default_streaming");
}
TEST(RuntimeParity, SmallGru) { CheckParity(Small(Variant::kGru), "small_gru"); }
TEST(RuntimeParity, SmallVae) {
  ModelConfig m = Small(Variant::kVae);
  m.latent_dim = 8;
  CheckParity(m, "small_vae");
}
TEST(RuntimeParity, NoStabilizer) {
  ModelConfig m = Small(Variant::kPaper);
  m.stabilizer = false;
  CheckParity(m, "small_no_stabilizer");
}
TEST(RuntimeParity, PredictTranslation) {
  ModelConfig m = Small(Variant::kStreaming);
  m.predict_translation = true;
  CheckParity(m, "small_predict_translation");
}
TEST(RuntimeParity, FootContacts) {
  ModelConfig m = Small(Variant::kStreaming);
  m.foot_contacts = true;
  CheckParity(m, "small_foot_contacts");
  m.predict_translation = true;  // both extra heads: translation, then contacts
  CheckParity(m, "small_translation_and_foot_contacts");
}
// The derived pelvis orientation of the no-Stabilizer ablation: with the predicted chain equal
// to the true one, it is the true pelvis orientation.
TEST(RuntimeParity, PelvisFromHeadRecoversThePelvis) {
  torch::manual_seed(3);
  torch::Tensor local = torch::randn({4, J, 6});
  torch::Tensor R = SixDToMatrixTorch(local);  // [4, 22, 3, 3]
  torch::Tensor head = R.select(1, 0);
  for (int j : {3, 6, 9, 12, 15}) head = torch::matmul(head, R.select(1, j));
  torch::Tensor head6d = torch::cat({head.select(-1, 0), head.select(-1, 1)}, -1);
  torch::Tensor want = torch::cat({R.select(1, 0).select(-1, 0), R.select(1, 0).select(-1, 1)}, -1);
  torch::Tensor got = PelvisFromHeadTorch(head6d, local.narrow(1, 1, 21).reshape({4, 126}));
  EXPECT_LT((got - want).abs().max().item<double>(), 1e-5);
}

}  // namespace
}  // namespace ap
