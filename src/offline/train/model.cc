// The AvatarPoser network, torch FK, loss, fast CPU GEMM and safetensors export; see model.h.
#include "offline/train/model.h"

#include <dlfcn.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/safetensors.h"
#include "core/skeleton.h"
#include "runtime/features.h"
#include "runtime/network.h"
#include "runtime/weights_metadata.h"

namespace ap {

// ---- fast CPU GEMM: oneDNN's row-major dnnl_sgemm, looked up in the loaded libdnnl ----

namespace {

using SgemmFn = int (*)(char, char, int64_t, int64_t, int64_t, float, const float*, int64_t,
                        const float*, int64_t, float, float*, int64_t);

SgemmFn Sgemm() {
  static SgemmFn fn = [] {
    void* p = dlsym(RTLD_DEFAULT, "dnnl_sgemm");
    if (!p) {
      void* h = dlopen("libdnnl.so.2", RTLD_NOW | RTLD_GLOBAL);
      if (h) p = dlsym(h, "dnnl_sgemm");
    }
    return reinterpret_cast<SgemmFn>(p);
  }();
  return fn;
}

bool g_fast_gemm = true;

bool UseFast(const torch::Tensor& t) {
  return g_fast_gemm && Sgemm() && t.device().is_cpu() && t.scalar_type() == torch::kFloat;
}

// C[M,N] = alpha op(A) op(B) + beta C, row-major, contiguous operands.
void Gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, const float* A, const float* B,
          float beta, float* C) {
  const int rc = Sgemm()(ta ? 'T' : 'N', tb ? 'T' : 'N', M, N, K, 1.f, A, ta ? M : K, B, tb ? K : N,
                         beta, C, N);
  if (rc != 0) throw Error("dnnl_sgemm failed with status " + std::to_string(rc));
}

// Batched GEMM over N independent products, parallel over the batch (each sgemm then runs
// single-threaded inside the parallel region).
void GemmBatched(int64_t batch, bool ta, bool tb, int64_t M, int64_t N, int64_t K, const float* A,
                 const float* B, float* C) {
  const int64_t sa = M * K, sb = K * N, sc = M * N;
  at::parallel_for(0, batch, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b)
      Gemm(ta, tb, M, N, K, A + b * sa, B + b * sb, 0.f, C + b * sc);
  });
}

struct FastLinear : public torch::autograd::Function<FastLinear> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               const torch::Tensor& w, const torch::Tensor& b) {
    const int64_t M = x.size(0), K = x.size(1), N = w.size(0);
    torch::Tensor y = b.unsqueeze(0)
                          .expand({M, N})
                          .clone();  // a copy even when M == 1: sgemm accumulates into it
    Gemm(false, true, M, N, K, x.data_ptr<float>(), w.data_ptr<float>(), 1.f, y.data_ptr<float>());
    ctx->save_for_backward({x, w});
    return y;
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    auto saved = ctx->get_saved_variables();
    const torch::Tensor& x = saved[0];
    const torch::Tensor& w = saved[1];
    torch::Tensor g = grads[0].contiguous();
    const int64_t M = x.size(0), K = x.size(1), N = w.size(0);
    torch::Tensor dx, dw, db;
    if (ctx->needs_input_grad(0)) {
      dx = torch::empty({M, K}, x.options());
      Gemm(false, false, M, K, N, g.data_ptr<float>(), w.data_ptr<float>(), 0.f,
           dx.data_ptr<float>());
    }
    if (ctx->needs_input_grad(1)) {
      dw = torch::empty({N, K}, w.options());
      Gemm(true, false, N, K, M, g.data_ptr<float>(), x.data_ptr<float>(), 0.f,
           dw.data_ptr<float>());
    }
    if (ctx->needs_input_grad(2)) db = g.sum(0);
    return {dx, dw, db};
  }
};

// C = A B (trans_b false: B [N,K,P]) or A B^T (B [N,P,K]); A [N,M,K].
struct FastBmm : public torch::autograd::Function<FastBmm> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& a,
                               const torch::Tensor& b, bool trans_b) {
    const int64_t n = a.size(0), M = a.size(1), K = a.size(2);
    const int64_t P = trans_b ? b.size(1) : b.size(2);
    torch::Tensor c = torch::empty({n, M, P}, a.options());
    GemmBatched(n, false, trans_b, M, P, K, a.data_ptr<float>(), b.data_ptr<float>(),
                c.data_ptr<float>());
    ctx->save_for_backward({a, b});
    ctx->saved_data["trans_b"] = trans_b;
    return c;
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    auto saved = ctx->get_saved_variables();
    const torch::Tensor& a = saved[0];
    const torch::Tensor& b = saved[1];
    const bool trans_b = ctx->saved_data["trans_b"].toBool();
    torch::Tensor g = grads[0].contiguous();
    const int64_t n = a.size(0), M = a.size(1), K = a.size(2), P = g.size(2);
    torch::Tensor da = torch::empty_like(a), db = torch::empty_like(b);
    // C = A B:   dA = G B^T, dB = A^T G.   C = A B^T: dA = G B, dB = G^T A.
    GemmBatched(n, false, !trans_b, M, K, P, g.data_ptr<float>(), b.data_ptr<float>(),
                da.data_ptr<float>());
    if (trans_b)
      GemmBatched(n, true, false, P, K, M, g.data_ptr<float>(), a.data_ptr<float>(),
                  db.data_ptr<float>());
    else
      GemmBatched(n, true, false, K, P, M, a.data_ptr<float>(), g.data_ptr<float>(),
                  db.data_ptr<float>());
    return {da, db, torch::Tensor()};
  }
};

}  // namespace

void SetFastGemm(bool on) { g_fast_gemm = on; }
bool FastGemmAvailable() { return Sgemm() != nullptr; }

namespace {
bool NeedsGraph(std::initializer_list<const torch::Tensor*> ts) {
  if (!torch::GradMode::is_enabled()) return false;
  for (const torch::Tensor* t : ts)
    if (t->requires_grad()) return true;
  return false;
}
}  // namespace

torch::Tensor LinearOp(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b) {
  if (!UseFast(x)) return torch::nn::functional::linear(x, w, b);
  auto sizes = x.sizes().vec();
  sizes.back() = w.size(0);
  torch::Tensor x2 = x.reshape({-1, x.size(-1)}).contiguous();
  if (NeedsGraph({&x, &w, &b}))
    return FastLinear::apply(x2, w.contiguous(), b.contiguous()).view(sizes);
  // Forward only (validation, inference): no autograd node.
  const torch::Tensor wc = w.contiguous();
  const int64_t M = x2.size(0), K = x2.size(1), N = wc.size(0);
  torch::Tensor y =
      b.unsqueeze(0).expand({M, N}).clone();  // a copy even when M == 1: sgemm accumulates into it
  Gemm(false, true, M, N, K, x2.data_ptr<float>(), wc.data_ptr<float>(), 1.f, y.data_ptr<float>());
  return y.view(sizes);
}

torch::Tensor BmmOp(const torch::Tensor& a, const torch::Tensor& b, bool trans_b) {
  if (!UseFast(a)) return torch::bmm(a, trans_b ? b.transpose(1, 2) : b);
  torch::Tensor ac = a.contiguous(), bc = b.contiguous();
  if (NeedsGraph({&a, &b})) return FastBmm::apply(ac, bc, trans_b);
  const int64_t n = ac.size(0), M = ac.size(1), K = ac.size(2);
  const int64_t P = trans_b ? bc.size(1) : bc.size(2);
  torch::Tensor c = torch::empty({n, M, P}, ac.options());
  GemmBatched(n, false, trans_b, M, P, K, ac.data_ptr<float>(), bc.data_ptr<float>(),
              c.data_ptr<float>());
  return c;
}

// Dropout with a float mask from a counter-based hash (splitmix64) seeded by one draw from
// torch's default generator: deterministic for a seed whatever the thread count, saved and
// restored with the generator's state, and ~10x faster here than torch::dropout, whose
// bernoulli_ and bool-mask multiply dominate a CPU training step.
torch::Tensor DropoutOp(const torch::Tensor& x, double p, bool train) {
  if (!train || p <= 0) return x;
  if (!x.device().is_cpu() || x.scalar_type() != torch::kFloat) return torch::dropout(x, p, true);
  const auto seed = static_cast<uint64_t>(
      torch::randint(std::numeric_limits<int64_t>::max(), {1}, torch::kLong).item<int64_t>());
  torch::Tensor m = torch::empty(x.sizes(), x.options().requires_grad(false));
  float* mp = m.data_ptr<float>();
  const uint64_t thr = static_cast<uint64_t>(std::min(p, 1.0) * 4294967296.0);
  const float scale = static_cast<float>(1.0 / (1.0 - p));
  at::parallel_for(0, m.numel(), 1 << 16, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      uint64_t z = seed + static_cast<uint64_t>(i) * 0x9E3779B97F4A7C15ull;
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
      z ^= z >> 31;
      mp[i] = (z >> 32) >= thr ? scale : 0.f;
    }
  });
  return x * m;
}

// ReLU as threshold(x, 0, 0): the same values and gradient; the out-of-place relu op takes
// ~40x longer in this libtorch build.
torch::Tensor ReluOp(const torch::Tensor& x) { return torch::threshold(x, 0.0, 0.0); }

// ---- modules ----

LinearImpl::LinearImpl(int64_t in, int64_t out) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(in));  // nn.Linear's default
  weight = register_parameter("weight", torch::empty({out, in}).uniform_(-bound, bound));
  bias = register_parameter("bias", torch::empty({out}).uniform_(-bound, bound));
}

MlpImpl::MlpImpl(int64_t in, int64_t hidden, int64_t out) {
  l0 = register_module("0", Linear(in, hidden));
  l2 = register_module("2", Linear(hidden, out));
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) { return l2(ReluOp(l0(x))); }

SelfAttentionImpl::SelfAttentionImpl(int64_t d, int64_t heads, double dropout)
    : heads_(heads), dropout_(dropout) {
  // nn.MultiheadAttention: xavier_uniform in_proj, zero biases.
  in_proj_weight = register_parameter("in_proj_weight", torch::empty({3 * d, d}));
  torch::nn::init::xavier_uniform_(in_proj_weight);
  in_proj_bias = register_parameter("in_proj_bias", torch::zeros({3 * d}));
  out_proj = register_module("out_proj", Linear(d, d));
  torch::NoGradGuard ng;
  out_proj->bias.zero_();
}

torch::Tensor SelfAttentionImpl::forward(const torch::Tensor& x, int64_t queries, bool causal) {
  const int64_t B = x.size(0), T = x.size(1), D = x.size(2), H = heads_, hd = D / H;
  torch::Tensor q, k, v;
  if (queries == T) {
    torch::Tensor qkv = LinearOp(x, in_proj_weight, in_proj_bias);           // [B, T, 3D]
    qkv = qkv.view({B, T, 3, H, hd}).permute({2, 0, 3, 1, 4}).contiguous();  // [3, B, H, T, hd]
    q = qkv[0];
    k = qkv[1];
    v = qkv[2];
  } else {
    torch::Tensor xq = x.narrow(1, T - queries, queries);
    q = LinearOp(xq, in_proj_weight.narrow(0, 0, D), in_proj_bias.narrow(0, 0, D));
    q = q.view({B, queries, H, hd}).permute({0, 2, 1, 3});
    torch::Tensor kv =
        LinearOp(x, in_proj_weight.narrow(0, D, 2 * D), in_proj_bias.narrow(0, D, 2 * D));
    kv = kv.view({B, T, 2, H, hd}).permute({2, 0, 3, 1, 4}).contiguous();
    k = kv[0];
    v = kv[1];
  }
  q = (q * (1.0 / std::sqrt(static_cast<double>(hd)))).reshape({B * H, queries, hd});
  k = k.reshape({B * H, T, hd});
  v = v.reshape({B * H, T, hd});
  torch::Tensor scores = BmmOp(q, k, /*trans_b=*/true);  // [BH, queries, T]
  if (causal && T > 1) {
    // Query i (frame T - queries + i) may see frames <= its own.
    torch::Tensor qi = torch::arange(T - queries, T, x.options().dtype(torch::kLong)).unsqueeze(1);
    torch::Tensor kj = torch::arange(0, T, x.options().dtype(torch::kLong)).unsqueeze(0);
    torch::Tensor mask = (kj > qi).to(x.scalar_type()) * -1e30;  // [queries, T]
    scores = scores + mask;
  }
  torch::Tensor attn = torch::softmax(scores, -1);
  attn = DropoutOp(attn, dropout_, is_training());
  torch::Tensor o = BmmOp(attn, v, false);  // [BH, queries, hd]
  o = o.view({B, H, queries, hd}).permute({0, 2, 1, 3}).reshape({B, queries, D});
  return out_proj(o);
}

EncoderLayerImpl::EncoderLayerImpl(int64_t d, int64_t heads, int64_t ff, double dropout)
    : dropout_(dropout) {
  self_attn = register_module("self_attn", SelfAttention(d, heads, dropout));
  linear1 = register_module("linear1", Linear(d, ff));
  linear2 = register_module("linear2", Linear(ff, d));
  norm1 =
      register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
  norm2 =
      register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
}

torch::Tensor EncoderLayerImpl::forward(const torch::Tensor& x, int64_t queries, bool causal) {
  auto dropout = [&](const torch::Tensor& t) { return DropoutOp(t, dropout_, is_training()); };
  torch::Tensor xq = queries == x.size(1) ? x : x.narrow(1, x.size(1) - queries, queries);
  torch::Tensor h = norm1(xq + dropout(self_attn(x, queries, causal)));
  torch::Tensor f = linear2(dropout(ReluOp(linear1(h))));
  return norm2(h + dropout(f));
}

GruImpl::GruImpl(int64_t input, int64_t hidden, int64_t layers) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(hidden));  // nn.GRU's default
  auto param = [&](const std::string& name, std::vector<int64_t> shape) {
    return register_parameter(name, torch::empty(shape).uniform_(-bound, bound));
  };
  for (int64_t l = 0; l < layers; ++l) {
    const std::string n = "_l" + std::to_string(l);
    w_ih.push_back(param("weight_ih" + n, {3 * hidden, l == 0 ? input : hidden}));
    w_hh.push_back(param("weight_hh" + n, {3 * hidden, hidden}));
    b_ih.push_back(param("bias_ih" + n, {3 * hidden}));
    b_hh.push_back(param("bias_hh" + n, {3 * hidden}));
  }
}

torch::Tensor GruImpl::forward(const torch::Tensor& x) {
  const int64_t B = x.size(0), T = x.size(1), H = w_hh[0].size(1);
  torch::Tensor seq = x;
  for (size_t l = 0; l < w_ih.size(); ++l) {
    torch::Tensor gi = LinearOp(seq, w_ih[l], b_ih[l]);  // [B, T, 3H], all frames at once
    torch::Tensor h = torch::zeros({B, H}, x.options());
    std::vector<torch::Tensor> states;
    for (int64_t t = 0; t < T; ++t) {
      torch::Tensor g = gi.select(1, t);
      torch::Tensor gh = LinearOp(h, w_hh[l], b_hh[l]);
      torch::Tensor r = torch::sigmoid(g.narrow(1, 0, H) + gh.narrow(1, 0, H));
      torch::Tensor z = torch::sigmoid(g.narrow(1, H, H) + gh.narrow(1, H, H));
      torch::Tensor n = torch::tanh(g.narrow(1, 2 * H, H) + r * gh.narrow(1, 2 * H, H));
      h = (1 - z) * n + z * h;
      states.push_back(h);
    }
    seq = torch::stack(states, 1);
  }
  return seq;
}

EncoderImpl::EncoderImpl(const ModelConfig& cfg) {
  layers = register_module("layers", torch::nn::ModuleList());
  for (int i = 0; i < cfg.layers; ++i)
    layers->push_back(EncoderLayer(cfg.d_model, cfg.heads, cfg.ff, cfg.dropout));
}

AvatarPoserNetImpl::AvatarPoserNetImpl(const ModelConfig& cfg) : cfg_(cfg) {
  const int64_t D = cfg.d_model;
  int64_t heads_in = D;
  if (cfg.variant == Variant::kVae) {
    condition_encoder = register_module(
        "condition_encoder", Mlp(int64_t{cfg.window} * cfg.input_dim, cfg.decoder_hidden, D));
    posterior_encoder = register_module(
        "posterior_encoder", Mlp(132 + D, cfg.decoder_hidden, 2 * int64_t{cfg.latent_dim}));
    heads_in = D + cfg.latent_dim;
  } else {
    linear_embedding = register_module("linear_embedding", Linear(cfg.input_dim, D));
    if (cfg.variant == Variant::kGru)
      gru = register_module("gru", Gru(D, D, cfg.layers));
    else
      transformer_encoder = register_module("transformer_encoder", Encoder(cfg));
  }
  if (cfg.stabilizer)
    stabilizer = register_module("stabilizer", Mlp(heads_in, cfg.stabilizer_hidden, 6));
  joint_rotation_decoder =
      register_module("joint_rotation_decoder", Mlp(heads_in, cfg.decoder_hidden, 126));
  if (cfg.predict_translation)
    translation_decoder =
        register_module("translation_decoder", Mlp(heads_in, cfg.stabilizer_hidden, 3));
  if (cfg.foot_contacts)
    foot_contact_decoder =
        register_module("foot_contact_decoder", Mlp(heads_in, cfg.stabilizer_hidden, 2));
}

torch::Tensor AvatarPoserNetImpl::Hidden(const torch::Tensor& x, bool all_frames, bool fast_last,
                                         const torch::Tensor& targets, torch::Tensor* kl) {
  if (x.dim() != 3 || x.size(2) != cfg_.input_dim)
    throw Error("AvatarPoserNet: input must be [batch, frames, " + std::to_string(cfg_.input_dim) +
                "]");
  const int64_t B = x.size(0), T = x.size(1), F = x.size(2), W = cfg_.window;
  if (cfg_.variant == Variant::kVae) {
    // The last `window` frames, flattened; a growing window repeats its oldest frame in front.
    torch::Tensor w = x;
    if (T > W) w = x.narrow(1, T - W, W);
    if (T < W) w = torch::cat({x.narrow(1, 0, 1).expand({B, W - T, F}), x}, 1);
    torch::Tensor c = condition_encoder(w.reshape({B, W * F}));
    torch::Tensor z;
    if (targets.defined()) {
      torch::Tensor ml = posterior_encoder(torch::cat({targets.select(1, T - 1), c}, -1));
      torch::Tensor mu = ml.narrow(1, 0, cfg_.latent_dim);
      torch::Tensor logvar = ml.narrow(1, cfg_.latent_dim, cfg_.latent_dim).clamp(-10, 10);
      z = mu + torch::randn_like(mu) * torch::exp(0.5 * logvar);
      *kl = (-0.5 * (1 + logvar - mu * mu - torch::exp(logvar))).sum(-1).mean();
    } else {
      z = torch::zeros({B, cfg_.latent_dim}, c.options());
    }
    return torch::cat({c, z}, -1);
  }
  torch::Tensor h = linear_embedding(x);
  if (cfg_.variant == Variant::kGru) {
    h = gru(h);
  } else {
    const bool causal = cfg_.causal();
    const auto& layers = transformer_encoder->layers;
    for (size_t i = 0; i < layers->size(); ++i) {
      const bool last = i + 1 == layers->size();
      // Causal attention: the last frame's result needs only the last frame in the last layer.
      const int64_t queries = (last && !all_frames && fast_last) ? 1 : T;
      h = transformer_encoder->layers->ptr<EncoderLayerImpl>(i)->forward(h, queries, causal);
    }
  }
  if (!all_frames) h = h.select(1, h.size(1) - 1);  // [B, D]
  return h;
}

torch::Tensor AvatarPoserNetImpl::Heads(const torch::Tensor& h, const torch::Tensor& x_frames) {
  torch::Tensor local = joint_rotation_decoder(h);
  torch::Tensor ori =
      cfg_.stabilizer ? stabilizer(h) : PelvisFromHeadTorch(x_frames.narrow(-1, 0, 6), local);
  std::vector<torch::Tensor> parts = {ori, local};
  if (cfg_.predict_translation) parts.push_back(translation_decoder(h));
  if (cfg_.foot_contacts) parts.push_back(foot_contact_decoder(h));
  return torch::cat(parts, -1);
}

torch::Tensor AvatarPoserNetImpl::forward(const torch::Tensor& x) {
  const bool all = cfg_.all_frames();
  torch::Tensor h = Hidden(x, all, cfg_.last_frame_fast_path, {}, nullptr);
  return Heads(h, all ? x : x.select(1, x.size(1) - 1));
}
torch::Tensor AvatarPoserNetImpl::ForwardLast(const torch::Tensor& x) {
  torch::Tensor h = Hidden(x, false, cfg_.last_frame_fast_path, {}, nullptr);
  return Heads(h, x.select(1, x.size(1) - 1));
}
torch::Tensor AvatarPoserNetImpl::ForwardFull(const torch::Tensor& x) {
  if (cfg_.variant == Variant::kVae) return ForwardLast(x);
  torch::Tensor y = Heads(Hidden(x, true, false, {}, nullptr), x);
  return cfg_.all_frames() ? y : y.select(1, y.size(1) - 1);
}
AvatarPoserNetImpl::TrainOutput AvatarPoserNetImpl::ForwardTrain(const torch::Tensor& x,
                                                                 const torch::Tensor& targets) {
  if (cfg_.variant != Variant::kVae) return {forward(x), {}};
  TrainOutput o;
  torch::Tensor h = Hidden(x, false, cfg_.last_frame_fast_path, targets, &o.kl);
  o.pred = Heads(h, x.select(1, x.size(1) - 1));
  return o;
}

long long AvatarPoserNetImpl::ParameterCount() const {
  long long n = 0;
  for (const auto& p : parameters()) n += p.numel();
  return n;
}

long long CountParameters(const ModelConfig& cfg) {
  torch::NoGradGuard ng;
  return AvatarPoserNet(cfg)->ParameterCount();
}

// ---- rotations, FK, loss ----

torch::Tensor SixDToMatrixTorch(const torch::Tensor& d) {
  namespace F = torch::nn::functional;
  torch::Tensor a = d.narrow(-1, 0, 3), b = d.narrow(-1, 3, 3);
  torch::Tensor x = F::normalize(a, F::NormalizeFuncOptions().dim(-1).eps(1e-8));
  torch::Tensor y = b - (x * b).sum(-1, true) * x;
  y = F::normalize(y, F::NormalizeFuncOptions().dim(-1).eps(1e-8));
  torch::Tensor z = torch::cross(x, y, -1);
  return torch::stack({x, y, z}, -1);  // columns
}

torch::Tensor PelvisFromHeadTorch(const torch::Tensor& head6d, const torch::Tensor& local126) {
  torch::Tensor chain;
  for (int j : {smpl::kSpine1, smpl::kSpine2, smpl::kSpine3, smpl::kNeck, smpl::kHead}) {
    torch::Tensor r = SixDToMatrixTorch(local126.narrow(-1, 6 * (j - 1), 6));
    chain = chain.defined() ? torch::matmul(chain, r) : r;
  }
  torch::Tensor p = torch::matmul(SixDToMatrixTorch(head6d), chain.transpose(-1, -2));
  return torch::cat({p.select(-1, 0), p.select(-1, 1)}, -1);
}

TorchFk::TorchFk(torch::Device device) {
  const Skeleton& s = Smpl22();
  std::vector<double> off;
  for (const Vec3& o : s.offsets)
    for (int i = 0; i < 3; ++i) off.push_back(o[i]);
  offsets_ = torch::from_blob(off.data(), {s.size(), 3}, torch::kDouble).clone().to(device);
  offsets_f_ = offsets_.to(torch::kFloat);
  parents_ = s.parents;
}

torch::Tensor TorchFk::Positions(const torch::Tensor& R) const {
  const int J = static_cast<int>(parents_.size());
  if (R.dim() != 4 || R.size(1) != J) throw Error("TorchFk: rotations must be [N, 22, 3, 3]");
  const int64_t N = R.size(0);
  std::vector<torch::Tensor> G(J), P(J);
  torch::Tensor off = R.scalar_type() == torch::kFloat ? offsets_f_ : offsets_.to(R.scalar_type());
  G[0] = R.select(1, 0);
  P[0] = off[0].unsqueeze(0).expand({N, 3});
  for (int j = 1; j < J; ++j) {
    const int p = parents_[j];
    P[j] = P[p] + torch::matmul(G[p], off[j]);  // [N,3,3] x [3] -> [N,3]
    bool leaf = true;
    for (int c = j + 1; c < J; ++c) leaf = leaf && parents_[c] != j;
    if (!leaf) G[j] = torch::matmul(G[p], R.select(1, j));
  }
  return torch::stack(P, 1);
}

LossParts AvatarPoserLoss(const torch::Tensor& pred, const torch::Tensor& target,
                          const LossConfig& w, const TorchFk& fk, const ModelArch& arch,
                          int64_t window, const torch::Tensor& contacts) {
  const int64_t N = pred.size(0);
  LossParts l;
  l.ori = (pred.narrow(1, 0, 6) - target.narrow(1, 0, 6)).abs().mean();
  l.rot = (pred.narrow(1, 6, 126) - target.narrow(1, 6, 126)).abs().mean();
  torch::Tensor p_pred =
      fk.Positions(SixDToMatrixTorch(pred.narrow(1, 0, 132).reshape({N, 22, 6})));
  torch::Tensor p_gt;
  {
    torch::NoGradGuard ng;
    p_gt = fk.Positions(SixDToMatrixTorch(target.view({N, 22, 6})));
  }
  l.fk = (p_pred - p_gt).abs().mean();
  l.total = w.w_ori * l.ori + w.w_rot * l.rot + w.w_fk * l.fk;
  // Frame-to-frame change of positions [N, J, 3] within each window: [N / window, window - 1, J,
  // 3].
  const auto step = [&](const torch::Tensor& p) {
    torch::Tensor q = p.view({N / window, window, p.size(1), 3});
    return q.narrow(1, 1, window - 1) - q.narrow(1, 0, window - 1);
  };
  if (w.w_vel > 0 && window > 1)
    l.total = l.total + w.w_vel * (step(p_pred) - step(p_gt)).abs().mean();
  if (arch.predict_translation) {  // regressed pelvis position relative to the head
    torch::Tensor rel = p_gt.select(1, 0) - p_gt.select(1, smpl::kHead);
    l.total = l.total + w.w_trans * (pred.narrow(1, 132, 3) - rel).abs().mean();
  }
  if (arch.foot_contacts) {
    if (!contacts.defined() || contacts.numel() != 2 * N)
      throw Error("AvatarPoserLoss: a foot-contact model needs the windows' contacts [N, 2]");
    const torch::Tensor c = contacts.view({N, 2});
    l.contact =
        torch::binary_cross_entropy_with_logits(pred.narrow(1, arch.foot_contact_column(), 2), c);
    l.total = l.total + w.w_contact * l.contact;
    if (w.w_slide > 0 && window > 1) {
      // The body hangs under the tracked head, so a foot's world motion is the head's plus its
      // own relative to the head: the ground truth's foot stands still where it touches, and a
      // prediction's foot slides by its head-relative change minus the ground truth's.
      const auto foot_from_head = [&](const torch::Tensor& p) {
        return torch::stack({p.select(1, smpl::kLeftFoot), p.select(1, smpl::kRightFoot)}, 1) -
               p.select(1, smpl::kHead).unsqueeze(1);
      };
      const torch::Tensor slide = (step(foot_from_head(p_pred)) - step(foot_from_head(p_gt)))
                                      .norm(2, -1);  // [N / window, window - 1, 2]
      const torch::Tensor both = c.view({N / window, window, 2});
      const torch::Tensor held = both.narrow(1, 1, window - 1) * both.narrow(1, 0, window - 1);
      l.slide = (slide * held).sum() / held.sum().clamp_min(1.0);
      l.total = l.total + w.w_slide * l.slide;
    }
  }
  return l;
}

// ---- safetensors ----

void ExportSafetensors(AvatarPoserNet& model, const TrainConfig& cfg, long long iteration,
                       const std::string& path, bool fp16) {
  SafeTensorsWriter w;
  for (const auto& item : model->named_parameters()) {
    if (item.key().rfind("posterior_encoder.", 0) == 0) continue;  // training only
    torch::Tensor t = item.value().detach().to(torch::kCPU, torch::kFloat).contiguous();
    w.Add(item.key(), t.sizes().vec(), t.data_ptr<float>(),
          fp16 ? TensorDType::kF16 : TensorDType::kF32);
  }
  for (const auto& [key, value] : ExportMetadata(cfg.model, iteration, cfg.ToJson()))
    w.SetMetadata(key, value);
  AddSelfCheck(&w, path);  // the runtime's outputs on the probe window, checked at every load
  w.Write(path);
}

void LoadSafetensors(AvatarPoserNet& model, const std::string& path) {
  SafeTensors st = SafeTensors::Load(path);
  torch::NoGradGuard ng;
  for (auto& item : model->named_parameters()) {
    if (item.key().rfind("posterior_encoder.", 0) == 0) continue;  // not exported
    const auto shape = item.value().sizes().vec();
    if (item.key() == "linear_embedding.weight" && st.Has(item.key()) &&
        st.Info(item.key()).shape.size() == 2 && st.Info(item.key()).shape[1] == FeatureDim(3) &&
        shape[1] == FeatureDim(4) && st.Info(item.key()).shape[0] == shape[0]) {
      // A three-input network into a four-input one: its columns where the three trackers'
      // features lie, zero for the pelvis tracker's, so the new network starts as the old one.
      const std::vector<float> v = st.Floats(item.key(), {shape[0], FeatureDim(3)});
      torch::Tensor w = torch::zeros(item.value().sizes());
      auto a = w.accessor<float, 2>();
      for (int64_t r = 0; r < shape[0]; ++r)
        for (int k = 0; k < FeatureDim(3); ++k)
          a[r][FeatureColumnWithMoreTrackers(k, 3, 4)] =
              v[static_cast<std::size_t>(r * FeatureDim(3) + k)];
      item.value().copy_(w);
      continue;
    }
    // A network without foot contacts into one with them: the new head starts from its
    // initialisation, everything else from the file.
    if (item.key().rfind("foot_contact_decoder.", 0) == 0 && !st.Has(item.key())) continue;
    std::vector<float> v = st.Floats(item.key(), shape);
    item.value().copy_(torch::from_blob(v.data(), item.value().sizes(), torch::kFloat));
  }
}

}  // namespace ap
