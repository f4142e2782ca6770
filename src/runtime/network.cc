// AvatarPoser runtime network: weight loading and validation, window forward, streams; see
// network.h.
#include "runtime/network.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <set>
#include <sstream>
#include <vector>

#include "core/error.h"
#include "core/rotation.h"
#include "core/safetensors.h"
#include "core/skeleton.h"

namespace ap {

using kernels::Isa;
using kernels::PackedLinear;

namespace {

constexpr float kLnEps = 1e-5f;  // nn.LayerNorm / nn.TransformerEncoderLayer default
constexpr int kMaxWindow = 4096;

std::string ShapeStr(const std::vector<std::int64_t>& s) {
  std::ostringstream o;
  o << "[";
  for (std::size_t i = 0; i < s.size(); ++i) o << (i ? ", " : "") << s[i];
  o << "]";
  return o.str();
}

std::string ConfigStr(const NetworkConfig& c) {
  std::ostringstream o;
  o << "variant " << VariantName(c.variant) << ", input_dim " << c.input_dim << ", d_model "
    << c.d_model << ", layers " << c.layers << ", heads " << c.heads << ", ff " << c.ff
    << ", stabilizer_hidden " << c.stabilizer_hidden << ", decoder_hidden " << c.decoder_hidden
    << ", window " << c.window;
  if (!c.stabilizer) o << ", no stabilizer";
  if (c.predict_translation) o << ", predicts translation";
  if (c.variant == Variant::kVae) o << ", latent_dim " << c.latent_dim;
  return o.str();
}

std::string LayerName(int l, const std::string& rest) {
  return "transformer_encoder.layers." + std::to_string(l) + "." + rest;
}

// The configuration: from the trainer's config JSON when present, else from the tensor shapes
// and the metadata entries the shapes do not tell (variant, heads, window).
NetworkConfig ReadConfig(const SafeTensors& st, const std::string& origin) {
  NetworkConfig c;
  const WeightsMetadata& meta = st.metadata();
  if (std::optional<ModelArch> arch = ReadConfigArch(meta, origin)) {
    static_cast<ModelArch&>(c) = *arch;
  } else {
    auto dim = [&](const std::string& name, std::size_t i) -> int {
      if (!st.Has(name))
        throw Error(origin + ": tensor '" + name + "' is missing (and no config in __metadata__)");
      const auto& shape = st.Info(name).shape;
      if (shape.size() <= i || shape[i] <= 0 || shape[i] > (1 << 20))
        throw Error(origin + ": tensor '" + name + "' has shape " + ShapeStr(shape));
      return static_cast<int>(shape[i]);
    };
    c.d_model = dim("linear_embedding.weight", 0);
    c.input_dim = dim("linear_embedding.weight", 1);
    c.layers = 0;
    while (st.Has(LayerName(c.layers, "self_attn.in_proj_weight"))) ++c.layers;
    c.ff = dim(LayerName(0, "linear1.weight"), 0);
    c.stabilizer_hidden = dim("stabilizer.0.weight", 0);
    c.decoder_hidden = dim("joint_rotation_decoder.0.weight", 0);
    // What the shapes cannot tell must be said: a guess would run a different network.
    ReadArchEntries(meta, origin, &c);
  }
  const std::string where = origin + ": network config (" + ConfigStr(c) + "): ";
  if (c.input_dim <= 0 || c.d_model <= 0 || c.layers <= 0 || c.heads <= 0 || c.ff <= 0 ||
      c.stabilizer_hidden <= 0 || c.decoder_hidden <= 0 || c.latent_dim <= 0)
    throw Error(where + "sizes must be positive");
  if (c.d_model % c.heads != 0) throw Error(where + "d_model must be a multiple of heads");
  if (c.window < 1 || c.window > kMaxWindow)
    throw Error(where + "window must be in 1.." + std::to_string(kMaxWindow));
  for (int x : {c.input_dim, c.d_model, c.ff, c.stabilizer_hidden, c.decoder_hidden, c.latent_dim})
    if (x > (1 << 16)) throw Error(where + "a size is implausibly large");
  if (c.layers > 64) throw Error(where + "more than 64 layers");
  c.smoothing = ReadSmoothing(meta, origin);
  return c;
}

}  // namespace

struct LayerWeights {
  PackedLinear q, kv, out, ff1, ff2;
  std::vector<float> n1g, n1b, n2g, n2b;
};

struct GruLayerWeights {
  PackedLinear ih, hh;  // [3H, in], [3H, H]; gate rows r, z, n (nn.GRU)
};

struct PoseNetwork::Weights {
  NetworkConfig cfg;
  Isa isa = Isa::kPortable;
  kernels::Precision precision = kernels::Precision::kF32;  // of the encoder layers
  long long params = 0;
  PackedLinear emb;                  // transformer, gru
  std::vector<LayerWeights> layers;  // transformer
  std::vector<GruLayerWeights> gru;  // gru
  PackedLinear cond0, cond2;         // vae: condition_encoder.{0,2}
  // stabilizer.0, joint_rotation_decoder.0, translation_decoder.0 and foot_contact_decoder.0
  // (those present) stacked: [Hs + Hd + Ht + Hc, heads_input]
  PackedLinear head0;
  PackedLinear stab2, dec2, trans2, contact2;  // [6, Hs], [126, Hd], [3, Ht], [2, Hc]
  // Rows of the stabilizer / translation / foot-contact hidden layers (0: none).
  int hs = 0, ht = 0, hc = 0;
};

namespace {

using Weights = PoseNetwork::Weights;

// Rows of the heads' stacked hidden layer, or of the VAE's condition hidden layer if wider.
std::size_t HiddenFloats(const NetworkConfig& c) {
  return static_cast<std::size_t>((c.foot_contacts ? 3 : 2) * c.stabilizer_hidden +
                                  c.decoder_hidden);
}

// Buffers for one window computation (Forward, exact streams) with up to `window` frames.
struct WindowBuffers {
  kernels::AlignedFloats xa, xb, qkv, att, h1, ffh, attn_scratch, hid;
  kernels::AlignedFloats hin, gi, gh, flat;  // heads' input; GRU gates; VAE's flattened window
  void Init(const NetworkConfig& c) {
    const std::size_t W = static_cast<std::size_t>(c.window),
                      D = static_cast<std::size_t>(c.d_model);
    xa.Resize(W * D);
    xb.Resize(W * D);
    qkv.Resize(W * 3 * D);
    att.Resize(W * D);
    h1.Resize(W * D);
    ffh.Resize(W * static_cast<std::size_t>(c.ff));
    attn_scratch.Resize(kernels::AttentionScratchFloats(c.window, c.d_model / c.heads));
    hid.Resize(HiddenFloats(c));
    hin.Resize(static_cast<std::size_t>(c.heads_input()));
    if (c.variant == Variant::kGru) {
      gi.Resize(W * 3 * D);
      gh.Resize(3 * D);
    }
    if (c.variant == Variant::kVae) flat.Resize(W * static_cast<std::size_t>(c.input_dim));
  }
};

// Runs the encoder over T frames of embeddings x0 [T, D] (oldest first) and returns the last
// frame's final hidden state [D]. qkv0, when not null, holds layer 0's Q/K/V of the T frames
// ([T, 3D]). The last layer computes its query, attention and feed-forward for the last frame
// only (the other frames' outputs of that layer are never read); the other layers run on all
// T frames because their outputs are the next layer's keys and values.
const float* EncodeWindow(const Weights& w, WindowBuffers& b, const float* x0, const float* qkv0,
                          int T) {
  const NetworkConfig& c = w.cfg;
  const int D = c.d_model, D3 = 3 * D, hd = D / c.heads;
  const float* x = x0;
  float* ys[2] = {b.xa.data(), b.xb.data()};
  float* qkv = b.qkv.data();
  for (int l = 0; l < c.layers; ++l) {
    const LayerWeights& L = w.layers[static_cast<std::size_t>(l)];
    const bool last = l + 1 == c.layers;
    const int nq = last ? 1 : T, q0 = T - nq;
    const float* src = qkv;
    if (l == 0 && qkv0) {
      src = qkv0;
    } else {
      kernels::Linear(x + q0 * D, D, nq, L.q, qkv + q0 * D3, D3, nullptr, 0, false);
      kernels::Linear(x, D, T, L.kv, qkv + D, D3, nullptr, 0, false);
    }
    kernels::Attention(w.isa, src + q0 * D3, D3, nq, src + D, D3, src + 2 * D, D3, T, c.heads, hd,
                       c.causal() ? q0 : -1, b.att.data(), D, b.attn_scratch.data());
    float* h1 = b.h1.data();
    kernels::Linear(b.att.data(), D, nq, L.out, h1, D, x + q0 * D, D, false);
    kernels::LayerNorm(w.isa, h1, D, nq, D, L.n1g.data(), L.n1b.data(), kLnEps);
    kernels::Linear(h1, D, nq, L.ff1, b.ffh.data(), c.ff, nullptr, 0, true);
    float* y = ys[l % 2];
    kernels::Linear(b.ffh.data(), c.ff, nq, L.ff2, y, D, h1, D, false);
    kernels::LayerNorm(w.isa, y, D, nq, D, L.n2g.data(), L.n2b.data(), kLnEps);
    x = y;
  }
  return x;  // the last layer produced one row
}

// The "no Stabilizer" ablation's pelvis orientation (twin of PelvisFromHeadTorch in the
// trainer): the tracked head's rotation (the frame's first 6 features) times the inverse of the
// predicted chain spine1 * spine2 * spine3 * neck * head.
void PelvisFromHeadChain(const float* head6d, const float* local126, float* out6) {
  Mat3 chain = Mat3::Identity();
  for (int j : {smpl::kSpine1, smpl::kSpine2, smpl::kSpine3, smpl::kNeck, smpl::kHead})
    chain =
        chain *
        SixDToMatrix(Vec6(
            Eigen::Map<const Eigen::Matrix<float, 6, 1>>(local126 + 6 * (j - 1)).cast<double>()));
  const Mat3 head =
      SixDToMatrix(Vec6(Eigen::Map<const Eigen::Matrix<float, 6, 1>>(head6d).cast<double>()));
  const Vec6 p = MatrixToSixD(Mat3(head * chain.transpose()));
  for (int i = 0; i < 6; ++i) out6[i] = static_cast<float>(p[i]);
}

// The output heads on the hidden states h [m, heads_input] (row stride ldh) of the frames whose
// features these are (row stride ldf); outputs [m, output_dim] (row stride ldo). hid holds
// m x HiddenFloats floats.
void Heads(const Weights& w, float* hid, const float* h, int ldh, const float* features, int ldf,
           float* out, int ldo, int m) {
  const NetworkConfig& c = w.cfg;
  const int hd = c.decoder_hidden, H = w.hs + hd + w.ht + w.hc;
  kernels::Linear(h, ldh, m, w.head0, hid, H, nullptr, 0, true);
  kernels::Linear(hid + w.hs, H, m, w.dec2, out + 6, ldo, nullptr, 0, false);
  if (c.stabilizer)
    kernels::Linear(hid, H, m, w.stab2, out, ldo, nullptr, 0, false);
  else
    for (int i = 0; i < m; ++i)
      PelvisFromHeadChain(features + i * ldf, out + i * ldo + 6, out + i * ldo);
  if (c.predict_translation)
    kernels::Linear(hid + w.hs + hd, H, m, w.trans2, out + 132, ldo, nullptr, 0, false);
  if (c.foot_contacts)
    kernels::Linear(hid + w.hs + hd + w.ht, H, m, w.contact2, out + c.foot_contact_column(), ldo,
                    nullptr, 0, false);
}

// One frame's heads (Forward, exact streams, GRU, VAE).
void Heads(const Weights& w, float* hid, const float* h, const float* features, float* out) {
  Heads(w, hid, h, w.cfg.heads_input(), features, w.cfg.input_dim, out, w.cfg.output_dim(), 1);
}

float Sigmoid(float x) { return 1.f / (1.f + std::exp(-x)); }

// GRU layers over n frames from a zero state; gi0 [n, 3H] holds layer 0's input projections
// (W_ih x + b_ih). Buffers: gi [n, 3H], hs two of [n, H], gh [3H]. Returns the last frame's
// top-layer state [H].
const float* GruWindow(const Weights& w, const float* gi0, int n, float* gi, float* hs0, float* hs1,
                       float* gh) {
  const int H = w.cfg.d_model, H3 = 3 * H;
  float* hs[2] = {hs0, hs1};
  const float* below = nullptr;
  for (std::size_t l = 0; l < w.gru.size(); ++l) {
    const float* g = gi0;
    if (l > 0) {
      kernels::Linear(below, H, n, w.gru[l].ih, gi, H3, nullptr, 0, false);
      g = gi;
    }
    float* out = hs[l % 2];
    for (int t = 0; t < n; ++t) {
      const float* gt = g + t * H3;
      float* h = out + t * H;
      if (t == 0) {  // W_hh 0 + b_hh
        std::memcpy(gh, w.gru[l].hh.bias(), sizeof(float) * static_cast<std::size_t>(H3));
      } else {
        kernels::Linear(h - H, H, 1, w.gru[l].hh, gh, H3, nullptr, 0, false);
      }
      for (int i = 0; i < H; ++i) {
        const float r = Sigmoid(gt[i] + gh[i]);
        const float z = Sigmoid(gt[H + i] + gh[H + i]);
        const float c = std::tanh(gt[2 * H + i] + r * gh[2 * H + i]);
        const float prev = t == 0 ? 0.f : h[i - H];
        h[i] = (1 - z) * c + z * prev;
      }
    }
    below = out;
  }
  return below + (n - 1) * H;
}

// VAE-HMD's condition: the last `window` of `frames` feature rows (a growing window repeats its
// oldest frame in front), flattened, through condition_encoder; z = 0 after it. flat [W F],
// hid [Hd], h [D + latent].
void VaeCondition(const Weights& w, const float* rows, int frames, float* flat, float* hid,
                  float* h) {
  const NetworkConfig& c = w.cfg;
  const int W = c.window, F = c.input_dim, pad = W - frames;
  for (int t = 0; t < W; ++t)
    std::memcpy(flat + t * F, rows + std::max(0, t - pad) * F,
                sizeof(float) * static_cast<std::size_t>(F));
  kernels::Linear(flat, W * F, 1, w.cond0, hid, c.decoder_hidden, nullptr, 0, true);
  kernels::Linear(hid, c.decoder_hidden, 1, w.cond2, h, c.d_model, nullptr, 0, false);
  std::fill(h + c.d_model, h + c.d_model + c.latent_dim, 0.f);
}

// The feed-forward's first product at int8 is bf16 (float32 where bf16 is not fast): its
// inputs, the attention block's LayerNorm outputs, have a few large channels, and int8 rows
// scaled by their largest value added jitter (P1 MPJVE +12.6%, docs/runtime.md "Precisions").
kernels::Precision Ff1Precision(kernels::Precision p) {
  if (p != kernels::Precision::kInt8) return p;
  return kernels::HasFastPrecision(kernels::Precision::kBF16) ? kernels::Precision::kBF16
                                                              : kernels::Precision::kF32;
}

std::shared_ptr<const Weights> BuildWeights(const SafeTensors& st, const std::string& origin,
                                            kernels::Precision precision) {
  auto w = std::make_shared<Weights>();
  w->cfg = ReadConfig(st, origin);
  w->isa = kernels::DefaultIsa();
  w->precision = w->cfg.transformer() ? precision : kernels::Precision::kF32;
  const NetworkConfig& c = w->cfg;
  const std::int64_t D = c.d_model, F = c.input_dim, FF = c.ff, Hs = c.stabilizer_hidden,
                     Hd = c.decoder_hidden;

  std::set<std::string> expected;
  auto get = [&](const std::string& name, std::vector<std::int64_t> shape) {
    expected.insert(name);
    if (!st.Has(name))
      throw Error(origin + ": tensor '" + name + "' is missing (expected shape " + ShapeStr(shape) +
                  " for " + ConfigStr(c) + ")");
    const auto& have = st.Info(name).shape;
    if (have != shape)
      throw Error(origin + ": tensor '" + name + "' has shape " + ShapeStr(have) +
                  ", but the network config (" + ConfigStr(c) + ") needs " + ShapeStr(shape));
    std::vector<float> v = st.Floats(name);
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v[i]))
        throw Error(origin + ": tensor '" + name + "' holds a non-finite value at index " +
                    std::to_string(i));
      // Trained weights are O(1); one beyond this bound is damage, and would overflow float32
      // in a forward pass (found by fuzz_weights: a 1e37 embedding gave infinite outputs).
      if (std::abs(v[i]) > kMaxWeightMagnitude)
        throw Error(origin + ": tensor '" + name + "' holds " + std::to_string(v[i]) +
                    " at index " + std::to_string(i) + ", beyond +-1e6: not a trained network");
    }
    w->params += static_cast<long long>(v.size());
    return v;
  };
  auto linear = [&](PackedLinear& p, const std::string& prefix, std::int64_t n, std::int64_t k,
                    kernels::Precision pr = kernels::Precision::kF32) {
    std::vector<float> wt = get(prefix + ".weight", {n, k});
    std::vector<float> b = get(prefix + ".bias", {n});
    p.Pack(wt.data(), b.data(), static_cast<int>(n), static_cast<int>(k), w->isa, pr);
  };

  if (c.variant == Variant::kVae) {
    linear(w->cond0, "condition_encoder.0", Hd, c.window * F);
    linear(w->cond2, "condition_encoder.2", D, Hd);
  } else {
    linear(w->emb, "linear_embedding", D, F);
  }
  if (c.variant == Variant::kGru) {
    w->gru.resize(static_cast<std::size_t>(c.layers));
    for (int l = 0; l < c.layers; ++l) {
      GruLayerWeights& G = w->gru[static_cast<std::size_t>(l)];
      const std::string n = "_l" + std::to_string(l);
      std::vector<float> wi = get("gru.weight_ih" + n, {3 * D, D}),
                         bi = get("gru.bias_ih" + n, {3 * D});
      std::vector<float> wh = get("gru.weight_hh" + n, {3 * D, D}),
                         bh = get("gru.bias_hh" + n, {3 * D});
      G.ih.Pack(wi.data(), bi.data(), 3 * c.d_model, c.d_model, w->isa);
      G.hh.Pack(wh.data(), bh.data(), 3 * c.d_model, c.d_model, w->isa);
    }
  }
  w->layers.resize(c.transformer() ? static_cast<std::size_t>(c.layers) : 0);
  for (int l = 0; l < static_cast<int>(w->layers.size()); ++l) {
    LayerWeights& L = w->layers[static_cast<std::size_t>(l)];
    std::vector<float> in_w = get(LayerName(l, "self_attn.in_proj_weight"), {3 * D, D});
    std::vector<float> in_b = get(LayerName(l, "self_attn.in_proj_bias"), {3 * D});
    const std::size_t DD = static_cast<std::size_t>(D * D), Du = static_cast<std::size_t>(D);
    const kernels::Precision pr = w->precision;
    L.q.Pack(in_w.data(), in_b.data(), c.d_model, c.d_model, w->isa, pr);
    L.kv.Pack(in_w.data() + DD, in_b.data() + Du, 2 * c.d_model, c.d_model, w->isa, pr);
    linear(L.out, LayerName(l, "self_attn.out_proj"), D, D, pr);
    linear(L.ff1, LayerName(l, "linear1"), FF, D, Ff1Precision(pr));
    linear(L.ff2, LayerName(l, "linear2"), D, FF, pr);
    L.n1g = get(LayerName(l, "norm1.weight"), {D});
    L.n1b = get(LayerName(l, "norm1.bias"), {D});
    L.n2g = get(LayerName(l, "norm2.weight"), {D});
    L.n2b = get(LayerName(l, "norm2.bias"), {D});
  }
  {
    const std::int64_t Hin = c.heads_input();
    std::vector<float> h0, h0b;
    auto stack = [&](const std::string& prefix, std::int64_t rows) {
      std::vector<float> wt = get(prefix + ".0.weight", {rows, Hin}),
                         b = get(prefix + ".0.bias", {rows});
      h0.insert(h0.end(), wt.begin(), wt.end());
      h0b.insert(h0b.end(), b.begin(), b.end());
    };
    if (c.stabilizer) stack("stabilizer", Hs);
    stack("joint_rotation_decoder", Hd);
    if (c.predict_translation) stack("translation_decoder", Hs);
    if (c.foot_contacts) stack("foot_contact_decoder", Hs);
    w->hs = c.stabilizer ? c.stabilizer_hidden : 0;
    w->ht = c.predict_translation ? c.stabilizer_hidden : 0;
    w->hc = c.foot_contacts ? c.stabilizer_hidden : 0;
    w->head0.Pack(h0.data(), h0b.data(), static_cast<int>(h0b.size()), c.heads_input(), w->isa);
  }
  if (c.stabilizer) linear(w->stab2, "stabilizer.2", 6, Hs);
  linear(w->dec2, "joint_rotation_decoder.2", 126, Hd);
  if (c.predict_translation) linear(w->trans2, "translation_decoder.2", 3, Hs);
  if (c.foot_contacts) linear(w->contact2, "foot_contact_decoder.2", 2, Hs);

  for (const std::string& name : st.Names())
    if (!expected.count(name))
      throw Error(origin + ": unexpected tensor '" + name + "': not part of a network with " +
                  ConfigStr(c) + " (does the config in __metadata__ match the weights?)");
  return w;
}

}  // namespace

// ---- PoseNetwork ----

struct PoseNetwork::Scratch {
  WindowBuffers b;
  kernels::AlignedFloats x0;
};

PoseNetwork::PoseNetwork() = default;
PoseNetwork::~PoseNetwork() = default;
PoseNetwork::PoseNetwork(PoseNetwork&&) noexcept = default;
PoseNetwork& PoseNetwork::operator=(PoseNetwork&&) noexcept = default;

PoseNetwork::PoseNetwork(const PoseNetwork& other) : w_(other.w_) {
  if (w_) {
    scratch_ = std::make_unique<Scratch>();
    scratch_->b.Init(w_->cfg);
    scratch_->x0.Resize(static_cast<std::size_t>(w_->cfg.window * w_->cfg.d_model));
  }
}

PoseNetwork& PoseNetwork::operator=(const PoseNetwork& other) {
  if (this != &other) *this = PoseNetwork(other);
  return *this;
}

PoseNetwork PoseNetwork::FromSafeTensors(const SafeTensors& st, const std::string& origin,
                                         const LoadOptions& options) {
  return Build(st, origin, true, options);
}

PoseNetwork PoseNetwork::Build(const SafeTensors& st, const std::string& origin,
                               bool verify_self_check, const LoadOptions& options) {
  kernels::Precision precision = kernels::Precision::kF32;
  if (options.precision) {
    precision = *options.precision;
  } else if (const std::optional<kernels::Precision> p = ReadPrecision(st.metadata(), origin)) {
    // The file's precision where this CPU runs it fast (the portable int8 and bf16 loops are
    // slower than float32).
    precision = kernels::HasFastPrecision(*p) ? *p : kernels::Precision::kF32;
  }
  const bool verify = verify_self_check && st.metadata().count(kSelfCheckKey);
  PoseNetwork net;
  // A self-check runs in float32 (its tolerance is float32's), then the weights are converted.
  net.w_ = BuildWeights(st, origin, verify ? kernels::Precision::kF32 : precision);
  net.scratch_ = std::make_unique<Scratch>();
  net.scratch_->b.Init(net.w_->cfg);
  net.scratch_->x0.Resize(static_cast<std::size_t>(net.w_->cfg.window * net.w_->cfg.d_model));
  if (verify) {
    const std::vector<double> want = *ReadSelfCheck(st.metadata(), origin, net.output_dim());
    const std::vector<float> got = net.SelfCheckOutputs();
    double worst = 0, scale = 1;
    for (std::size_t k = 0; k < want.size(); ++k) {
      worst = std::max(worst, std::abs(got[k] - want[k]));
      scale = std::max(scale, std::abs(want[k]));
    }
    if (!(worst <= kSelfCheckTolerance * scale))
      throw Error(origin + ": the self-check fails: on the probe window the network's outputs " +
                  "differ from those stored at export by up to " + std::to_string(worst) +
                  ", so the config in __metadata__ (heads, window, sizes), a dtype or the " +
                  "tensors were changed after export (`avatarposer seal` seals a file edited " +
                  "on purpose)");
  }
  if (verify && precision != kernels::Precision::kF32) net.w_ = BuildWeights(st, origin, precision);
  return net;
}

std::vector<float> PoseNetwork::SelfCheckOutputs() {
  const NetworkConfig& c = config();
  std::vector<float> probe(static_cast<std::size_t>(c.window) * c.input_dim);
  for (int f = 0; f < c.window; ++f)
    for (int k = 0; k < c.input_dim; ++k)
      probe[static_cast<std::size_t>(f) * c.input_dim + k] =
          static_cast<float>(0.5 * std::sin(0.7 * k + 1.3 * f));
  std::vector<float> out(kMaxOutputDim);
  Forward(probe.data(), c.window, out.data());
  out.resize(static_cast<std::size_t>(output_dim()));
  return out;
}

std::string PoseNetwork::SelfCheck() { return SelfCheckEntry(SelfCheckOutputs()).second; }

void AddSelfCheck(SafeTensorsWriter* w, const std::string& origin) {
  const std::vector<std::uint8_t> bytes = w->Serialize();
  const SafeTensors st = SafeTensors::Parse(bytes.data(), bytes.size(), origin);
  // Built without verifying: a stale check in `w` is what this replaces.
  LoadOptions f32;
  f32.precision = kernels::Precision::kF32;
  const auto [key, value] =
      SelfCheckEntry(PoseNetwork::Build(st, origin, false, f32).SelfCheckOutputs());
  w->SetMetadata(key, value);
}

void RewriteWeights(const std::string& in, const std::string& out,
                    const WeightsMetadata& metadata) {
  const SafeTensors st = SafeTensors::Load(in);
  SafeTensorsWriter w;
  for (const auto& [key, value] : st.metadata())
    if (key != kSelfCheckKey) w.SetMetadata(key, value);
  for (const auto& [key, value] : metadata) w.SetMetadata(key, value);
  for (const std::string& name : st.Names()) {
    const SafeTensors::Entry& e = st.Info(name);
    // F16 survives the float round trip exactly; BF16 is widened to F32 (the writer's types).
    const TensorDType dtype = e.dtype == TensorDType::kF16 ? TensorDType::kF16 : TensorDType::kF32;
    w.Add(name, e.shape, st.Floats(name).data(), dtype);
  }
  AddSelfCheck(&w, out);
  w.Write(out);
}

PoseNetwork PoseNetwork::Load(const std::string& path, const LoadOptions& options) {
  SafeTensors st = SafeTensors::Load(path);  // names the path in its errors
  return FromSafeTensors(st, path, options);
}

const NetworkConfig& PoseNetwork::config() const { return w_->cfg; }
long long PoseNetwork::ParameterCount() const { return w_->params; }
kernels::Isa PoseNetwork::isa() const { return w_->isa; }
kernels::Precision PoseNetwork::precision() const { return w_->precision; }

void PoseNetwork::Forward(const float* window, int frames, float* out) {
  const NetworkConfig& c = w_->cfg;
  if (frames < 1 || frames > c.window)
    throw Error("PoseNetwork::Forward: " + std::to_string(frames) + " frames, expected 1.." +
                std::to_string(c.window));
  if (!window || !out) throw Error("PoseNetwork::Forward: null input or output");
  WindowBuffers& b = scratch_->b;
  const float* last = window + (frames - 1) * c.input_dim;
  if (c.variant == Variant::kVae) {
    VaeCondition(*w_, window, frames, b.flat.data(), b.hid.data(), b.hin.data());
    Heads(*w_, b.hid.data(), b.hin.data(), last, out);
    return;
  }
  kernels::Linear(window, c.input_dim, frames, w_->emb, scratch_->x0.data(), c.d_model, nullptr, 0,
                  false);
  const float* h = nullptr;
  if (c.variant == Variant::kGru) {
    kernels::Linear(scratch_->x0.data(), c.d_model, frames, w_->gru[0].ih, b.qkv.data(),
                    3 * c.d_model, nullptr, 0, false);
    h = GruWindow(*w_, b.qkv.data(), frames, b.gi.data(), b.xa.data(), b.xb.data(), b.gh.data());
  } else {
    h = EncodeWindow(*w_, b, scratch_->x0.data(), nullptr, frames);
  }
  Heads(*w_, b.hid.data(), h, last, out);
}

double PoseNetwork::ForwardFlops(int frames) const {
  const NetworkConfig& c = w_->cfg;
  const double T = frames, D = c.d_model, F = c.input_dim, FF = c.ff;
  const double heads_flops = 2.0 * c.heads_input() * (w_->hs + c.decoder_hidden + w_->ht + w_->hc) +
                             2.0 * (6 * w_->hs + 126 * c.decoder_hidden + 3 * w_->ht + 2 * w_->hc);
  if (c.variant == Variant::kVae)
    return 2.0 * c.window * F * c.decoder_hidden + 2.0 * c.decoder_hidden * D + heads_flops;
  if (c.variant == Variant::kGru)
    return 2 * T * F * D + c.layers * T * 2 * (2 * 3 * D * D) + heads_flops;
  const double pairs = c.causal() ? T * (T + 1) / 2 : T * T;
  const double full = T * 2 * (3 * D * D + D * D + 2 * D * FF) + 4 * pairs * D;
  const double last = T * 2 * (2 * D * D) + 2 * (2 * D * D + 2 * D * FF) + 4 * T * D;
  const double heads = 2 * D * (c.stabilizer_hidden + c.decoder_hidden) +
                       2.0 * (6 * c.stabilizer_hidden + 126 * c.decoder_hidden);
  return 2 * T * F * D + (c.layers - 1) * full + last + heads;
}

double PoseNetwork::StreamStepFlops(StreamMode mode) const {
  const NetworkConfig& c = w_->cfg;
  const double W = c.window, D = c.d_model, F = c.input_dim, FF = c.ff;
  if (c.variant == Variant::kVae) return ForwardFlops(c.window);
  if (c.variant == Variant::kGru) return ForwardFlops(c.window) - (W - 1) * 2 * (F * D + 3 * D * D);
  if (mode == StreamMode::kAuto)
    mode = c.causal() ? StreamMode::kLayerCache : StreamMode::kExactWindow;
  if (mode == StreamMode::kLayerCache) {
    const double heads = 2 * D * (c.stabilizer_hidden + c.decoder_hidden) +
                         2.0 * (6 * c.stabilizer_hidden + 126 * c.decoder_hidden);
    return 2 * F * D + c.layers * (2 * (3 * D * D + D * D + 2 * D * FF) + 4 * W * D) + heads;
  }
  // Forward on a full window less the embeddings and layer-0 projections of W - 1 old frames.
  const double saved_proj = c.layers > 1 ? 3 * D * D : 2 * D * D;
  return ForwardFlops(c.window) - (W - 1) * 2 * (F * D + saved_proj);
}

// ---- Stream ----

// The buffers of layer-cache steps of up to `rows` streams at once: row i of each belongs to
// the i-th stream of the step.
struct PoseNetwork::StreamBatch::Buffers {
  int rows = 0;
  kernels::AlignedFloats feats, xa, xb, q, kv, att, h1, ffh, hid, out, attn_scratch;
  int cache_width = 0;  // keys per row of a layer cache's transposed keys (window, rounded to 16)
  std::vector<PoseNetwork::Stream::State*> batched;  // StreamBatch::Push's layer-cache streams
  std::vector<int> index;                            // and their places in its arguments
  void Init(const NetworkConfig& c, int n) {
    rows = n;
    batched.reserve(static_cast<std::size_t>(n));
    index.reserve(static_cast<std::size_t>(n));
    const std::size_t N = static_cast<std::size_t>(n), D = static_cast<std::size_t>(c.d_model);
    feats.Resize(N * static_cast<std::size_t>(c.input_dim));
    for (auto* a : {&xa, &xb, &q, &att, &h1}) a->Resize(N * D);
    kv.Resize(N * 2 * D);
    ffh.Resize(N * static_cast<std::size_t>(c.ff));
    hid.Resize(N * HiddenFloats(c));
    out.Resize(N * static_cast<std::size_t>(c.output_dim()));
    cache_width = (c.window + 15) / 16 * 16;
    attn_scratch.Resize(kernels::CachedAttentionScratchFloats(cache_width, c.d_model / c.heads));
  }
};

struct PoseNetwork::Stream::State {
  std::shared_ptr<const Weights> w;
  StreamMode mode = StreamMode::kExactWindow;
  long long count = 0;
  // kExactWindow: the window's embeddings [n, D] and layer-0 Q/K/V [n, 3D], oldest first.
  int n = 0;
  kernels::AlignedFloats x0, qkv0;
  WindowBuffers b;
  // kLayerCache: per layer, a ring of `window` slots: the keys transposed, [D][cache_width]
  // (slot j of column c at c * cache_width + j, zero beyond), and the values [window][D]. The
  // visible keys are the filled slots 0.. in any order (attention without positions does not
  // depend on key order).
  std::vector<kernels::AlignedFloats> keys_t, values;
  int slot = 0;
  std::uint64_t batch_call = 0;  // the StreamBatch::Push call that last took this stream
  StreamBatch::Buffers one;      // kLayerCache: a step of this stream alone
  kernels::AlignedFloats rows;   // vae: the window's feature rows [n, F], oldest first
};

namespace {

using StreamState = PoseNetwork::Stream::State;

// One layer-cache step of n streams (states[i] takes b.feats row i, its outputs go to b.out row
// i): every product runs once on all n rows; attention runs per stream on its own cache.
void LayerCacheStep(const Weights& w, StreamState* const* states, int n,
                    PoseNetwork::StreamBatch::Buffers& b) {
  const NetworkConfig& c = w.cfg;
  const int D = c.d_model, W = c.window, hd = D / c.heads, F = c.input_dim, Wp = b.cache_width;
  const std::size_t row = sizeof(float) * static_cast<std::size_t>(D);
  float* x = b.xa.data();
  float* y = b.xb.data();
  kernels::Linear(b.feats.data(), F, n, w.emb, x, D, nullptr, 0, false);
  for (int l = 0; l < c.layers; ++l) {
    const LayerWeights& L = w.layers[static_cast<std::size_t>(l)];
    kernels::Linear(x, D, n, L.q, b.q.data(), D, nullptr, 0, false);
    kernels::Linear(x, D, n, L.kv, b.kv.data(), 2 * D, nullptr, 0, false);
    for (int i = 0; i < n; ++i) {
      StreamState& s = *states[i];
      float* kt = s.keys_t[static_cast<std::size_t>(l)].data();
      float* v = s.values[static_cast<std::size_t>(l)].data();
      const float* kv = b.kv.data() + i * 2 * D;
      for (int d = 0; d < D; ++d) kt[d * Wp + s.slot] = kv[d];
      std::memcpy(v + s.slot * D, kv + D, row);
      const int visible = static_cast<int>(std::min<long long>(s.count + 1, W));
      kernels::CachedAttention(w.isa, b.q.data() + i * D, kt, Wp, v, D, visible, c.heads, hd,
                               b.att.data() + i * D, b.attn_scratch.data());
    }
    kernels::Linear(b.att.data(), D, n, L.out, b.h1.data(), D, x, D, false);
    kernels::LayerNorm(w.isa, b.h1.data(), D, n, D, L.n1g.data(), L.n1b.data(), kLnEps);
    kernels::Linear(b.h1.data(), D, n, L.ff1, b.ffh.data(), c.ff, nullptr, 0, true);
    kernels::Linear(b.ffh.data(), c.ff, n, L.ff2, y, D, b.h1.data(), D, false);
    kernels::LayerNorm(w.isa, y, D, n, D, L.n2g.data(), L.n2b.data(), kLnEps);
    std::swap(x, y);
  }
  for (int i = 0; i < n; ++i) {
    states[i]->slot = (states[i]->slot + 1) % W;
    ++states[i]->count;
  }
  Heads(w, b.hid.data(), x, D, b.feats.data(), F, b.out.data(), c.output_dim(), n);
}

}  // namespace

PoseNetwork::Stream::Stream(const PoseNetwork& net, StreamMode mode)
    : s_(std::make_unique<State>()) {
  if (!net.w_) throw Error("PoseNetwork::Stream: network not loaded");
  const NetworkConfig& c = net.w_->cfg;
  if (mode == StreamMode::kAuto)
    mode = c.causal() ? StreamMode::kLayerCache : StreamMode::kExactWindow;
  if (mode == StreamMode::kLayerCache && !c.causal())
    throw Error(
        "PoseNetwork::Stream: the per-layer key/value cache needs the causal (\"streaming\") "
        "variant; the paper model's layers 2..L depend on the whole sliding window");
  s_->w = net.w_;
  s_->mode = mode;
  const std::size_t W = static_cast<std::size_t>(c.window), D = static_cast<std::size_t>(c.d_model);
  if (mode == StreamMode::kExactWindow) {
    s_->x0.Resize(W * D);
    s_->qkv0.Resize(W * 3 * D);  // gru: layer 0's input projections
    s_->b.Init(c);
    if (c.variant == Variant::kVae) s_->rows.Resize(W * static_cast<std::size_t>(c.input_dim));
  } else {
    s_->one.Init(c, 1);
    const std::size_t Wp = static_cast<std::size_t>(s_->one.cache_width);
    s_->keys_t.resize(static_cast<std::size_t>(c.layers));
    s_->values.resize(static_cast<std::size_t>(c.layers));
    for (auto& k : s_->keys_t) k.Resize(D * Wp);
    for (auto& v : s_->values) v.Resize(W * D);
  }
}

PoseNetwork::Stream::Stream(Stream&&) noexcept = default;
PoseNetwork::Stream& PoseNetwork::Stream::operator=(Stream&&) noexcept = default;
PoseNetwork::Stream::~Stream() = default;

void PoseNetwork::Stream::Reset() {
  s_->count = 0;
  s_->n = 0;
  s_->slot = 0;
}

long long PoseNetwork::Stream::frames() const { return s_->count; }
StreamMode PoseNetwork::Stream::mode() const { return s_->mode; }

void PoseNetwork::Stream::Push(const float* features, float* out) {
  if (!features || !out) throw Error("PoseNetwork::Stream::Push: null input or output");
  State& s = *s_;
  const Weights& w = *s.w;
  const NetworkConfig& c = w.cfg;
  const int D = c.d_model, D3 = 3 * D, W = c.window, F = c.input_dim;
  auto slide = [&](float* rows, int width) {  // drop the oldest row of a full window
    std::memmove(rows, rows + width, sizeof(float) * static_cast<std::size_t>((W - 1) * width));
  };
  if (c.variant == Variant::kVae) {
    if (s.n == W) slide(s.rows.data(), F), --s.n;
    std::memcpy(s.rows.data() + s.n * F, features, sizeof(float) * static_cast<std::size_t>(F));
    ++s.n;
    VaeCondition(w, s.rows.data(), s.n, s.b.flat.data(), s.b.hid.data(), s.b.hin.data());
    Heads(w, s.b.hid.data(), s.b.hin.data(), features, out);
  } else if (c.variant == Variant::kGru) {
    if (s.n == W) slide(s.qkv0.data(), D3), --s.n;
    kernels::Linear(features, F, 1, w.emb, s.x0.data(), D, nullptr, 0, false);
    kernels::Linear(s.x0.data(), D, 1, w.gru[0].ih, s.qkv0.data() + s.n * D3, D3, nullptr, 0,
                    false);
    ++s.n;
    const float* h = GruWindow(w, s.qkv0.data(), s.n, s.b.gi.data(), s.b.xa.data(), s.b.xb.data(),
                               s.b.gh.data());
    Heads(w, s.b.hid.data(), h, features, out);
  } else if (s.mode == StreamMode::kExactWindow) {
    if (s.n == W) {  // slide: drop the oldest frame (cheap next to the recomputation)
      std::memmove(s.x0.data(), s.x0.data() + D,
                   sizeof(float) * static_cast<std::size_t>((W - 1) * D));
      std::memmove(s.qkv0.data(), s.qkv0.data() + D3,
                   sizeof(float) * static_cast<std::size_t>((W - 1) * D3));
      --s.n;
    }
    float* x = s.x0.data() + s.n * D;
    float* qkv = s.qkv0.data() + s.n * D3;
    kernels::Linear(features, c.input_dim, 1, w.emb, x, D, nullptr, 0, false);
    kernels::Linear(x, D, 1, w.layers[0].q, qkv, D3, nullptr, 0, false);
    kernels::Linear(x, D, 1, w.layers[0].kv, qkv + D, D3, nullptr, 0, false);
    ++s.n;
    const float* h = EncodeWindow(w, s.b, s.x0.data(), s.qkv0.data(), s.n);
    Heads(w, s.b.hid.data(), h, features, out);
  } else {
    std::memcpy(s.one.feats.data(), features, sizeof(float) * static_cast<std::size_t>(F));
    State* one = &s;
    LayerCacheStep(w, &one, 1, s.one);  // counts the frame
    std::memcpy(out, s.one.out.data(), sizeof(float) * static_cast<std::size_t>(c.output_dim()));
    return;
  }
  ++s.count;
}

// ---- StreamBatch ----

PoseNetwork::StreamBatch::StreamBatch(const PoseNetwork& net, int max_streams)
    : w_(net.w_), b_(std::make_unique<Buffers>()) {
  if (!w_) throw Error("PoseNetwork::StreamBatch: network not loaded");
  if (max_streams < 1 || max_streams > (1 << 16))
    throw Error("PoseNetwork::StreamBatch: max_streams " + std::to_string(max_streams) +
                " is not in 1..65536");
  b_->Init(w_->cfg, max_streams);
}

PoseNetwork::StreamBatch::StreamBatch(StreamBatch&&) noexcept = default;
PoseNetwork::StreamBatch& PoseNetwork::StreamBatch::operator=(StreamBatch&&) noexcept = default;
PoseNetwork::StreamBatch::~StreamBatch() = default;
int PoseNetwork::StreamBatch::max_streams() const { return b_->rows; }

void PoseNetwork::StreamBatch::Push(Stream* const* streams, const float* const* features,
                                    float* const* out, int n) {
  auto fail = [](const std::string& what) {
    return Error("PoseNetwork::StreamBatch::Push: " + what);
  };
  if (n < 0 || n > b_->rows)
    throw fail(std::to_string(n) + " streams, this batch takes 0.." + std::to_string(b_->rows));
  if (n == 0) return;
  if (!streams || !features || !out) throw fail("null array");
  // Each call stamps its streams with a number no other call (of any batch) uses, so a stream
  // named twice is found in one pass.
  static std::atomic<std::uint64_t> calls{0};
  const std::uint64_t call = ++calls;
  for (int i = 0; i < n; ++i) {
    if (!streams[i] || !streams[i]->s_ || !features[i] || !out[i])
      throw fail("null stream, input or output at index " + std::to_string(i));
    Stream::State& s = *streams[i]->s_;
    if (s.w != w_)
      throw fail("the stream at index " + std::to_string(i) + " belongs to another network");
    if (s.batch_call == call) {
      int j = 0;
      while (streams[j] != streams[i]) ++j;
      throw fail("the stream at index " + std::to_string(i) + " is also at index " +
                 std::to_string(j));
    }
    s.batch_call = call;
  }
  const NetworkConfig& c = w_->cfg;
  const std::size_t F = static_cast<std::size_t>(c.input_dim),
                    O = static_cast<std::size_t>(c.output_dim());
  // The layer-cache streams go together (their order kept), the rest alone.
  std::vector<Stream::State*>& batched = b_->batched;
  std::vector<int>& index = b_->index;
  batched.clear();
  index.clear();
  for (int i = 0; i < n; ++i) {
    if (streams[i]->s_->mode != StreamMode::kLayerCache) {
      streams[i]->Push(features[i], out[i]);
      continue;
    }
    std::memcpy(b_->feats.data() + batched.size() * F, features[i], sizeof(float) * F);
    batched.push_back(streams[i]->s_.get());
    index.push_back(i);
  }
  if (batched.empty()) return;
  LayerCacheStep(*w_, batched.data(), static_cast<int>(batched.size()), *b_);
  for (std::size_t k = 0; k < batched.size(); ++k)
    std::memcpy(out[index[k]], b_->out.data() + k * O, sizeof(float) * O);
}

}  // namespace ap
