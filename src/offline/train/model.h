// The AvatarPoser network (and the GRU and VAE-HMD baselines, which share its embedding and
// output heads), differentiable SMPL-22 FK and the training loss in libtorch.
// Internal to the trainer, its tests and benchmarks: this header includes <torch/torch.h>, so
// only the few libtorch translation units may include it (trainer.h is the torch-free API).
//
// Tensor names follow the official PyTorch code (nn.TransformerEncoderLayer inside
// transformer_encoder.layers.N), so exported weights can be reproduced by a plain C++ engine:
//   linear_embedding.{weight,bias}
//   transformer_encoder.layers.N.self_attn.{in_proj_weight,in_proj_bias}
//   transformer_encoder.layers.N.self_attn.out_proj.{weight,bias}
//   transformer_encoder.layers.N.{linear1,linear2,norm1,norm2}.{weight,bias}
//   stabilizer.{0,2}.{weight,bias}, joint_rotation_decoder.{0,2}.{weight,bias}
// Ablations and baselines add (docs/weights-format.md):
//   translation_decoder.{0,2}.*                  predict_translation: pelvis position - head
//   gru.{weight_ih,weight_hh,bias_ih,bias_hh}_lN  "gru": nn.GRU (batch_first), d_model wide
//   condition_encoder.{0,2}.*                    "vae": flattened window -> d_model
//   posterior_encoder.{0,2}.*                    "vae", training only (not exported)
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "offline/train/trainer.h"

namespace ap {

// Uses oneDNN's sgemm (shipped with libtorch) for CPU float matrix products when available;
// otherwise, and on other devices, the plain torch ops. Default on.
void SetFastGemm(bool on);
bool FastGemmAvailable();

// y = x W^T + b over the last dimension of x (any leading dims).
torch::Tensor LinearOp(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b);
// Batched a @ b (trans_b: a @ b^T) of 3-D tensors [N, M, K] x [N, K, P] (or [N, P, K]).
torch::Tensor BmmOp(const torch::Tensor& a, const torch::Tensor& b, bool trans_b);

// Inverted dropout (training only) and ReLU, with fast CPU paths; see model.cc.
torch::Tensor DropoutOp(const torch::Tensor& x, double p, bool train);
torch::Tensor ReluOp(const torch::Tensor& x);

// A Linear layer with PyTorch's parameter names and initialisation.
class LinearImpl : public torch::nn::Module {
 public:
  LinearImpl(int64_t in, int64_t out);
  torch::Tensor forward(const torch::Tensor& x) { return LinearOp(x, weight, bias); }
  torch::Tensor weight, bias;
};
TORCH_MODULE(Linear);

// Linear -> ReLU -> Linear, registered as "0" and "2" like nn.Sequential.
class MlpImpl : public torch::nn::Module {
 public:
  MlpImpl(int64_t in, int64_t hidden, int64_t out);
  torch::Tensor forward(const torch::Tensor& x);
  Linear l0{nullptr}, l2{nullptr};
};
TORCH_MODULE(Mlp);

class SelfAttentionImpl : public torch::nn::Module {
 public:
  SelfAttentionImpl(int64_t d_model, int64_t heads, double dropout);
  // x [B, T, D]. Queries from the last `queries` frames only (queries <= T), causal: frame t
  // attends to frames <= t. Returns [B, queries, D].
  torch::Tensor forward(const torch::Tensor& x, int64_t queries, bool causal);
  torch::Tensor in_proj_weight, in_proj_bias;
  Linear out_proj{nullptr};
  int64_t heads_;
  double dropout_;
};
TORCH_MODULE(SelfAttention);

// nn.TransformerEncoderLayer (post-norm, ReLU) written out from its parts.
class EncoderLayerImpl : public torch::nn::Module {
 public:
  EncoderLayerImpl(int64_t d_model, int64_t heads, int64_t ff, double dropout);
  torch::Tensor forward(const torch::Tensor& x, int64_t queries, bool causal);
  SelfAttention self_attn{nullptr};
  Linear linear1{nullptr}, linear2{nullptr};
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  double dropout_;
};
TORCH_MODULE(EncoderLayer);

// nn.GRU (batch_first, zero initial state) written out from its gates with the trainer's fast
// products: parameters weight_ih_lN [3H, in], weight_hh_lN [3H, H], bias_ih_lN, bias_hh_lN
// [3H], gate rows r, z, n. (libtorch 1.13's CPU GRU took ~7 s per training step here.)
class GruImpl : public torch::nn::Module {
 public:
  GruImpl(int64_t input, int64_t hidden, int64_t layers);
  // x [B, T, input] -> the top layer's states [B, T, hidden].
  torch::Tensor forward(const torch::Tensor& x);
  std::vector<torch::Tensor> w_ih, w_hh, b_ih, b_hh;
};
TORCH_MODULE(Gru);

class EncoderImpl : public torch::nn::Module {
 public:
  EncoderImpl(const ModelConfig& cfg);
  torch::nn::ModuleList layers;
};
TORCH_MODULE(Encoder);

// The pose network of every variant. Outputs have cfg.output_dim() columns: 6D pelvis
// orientation, 21 x 6D local rotations (132), then the pelvis position relative to the head
// when predict_translation.
class AvatarPoserNetImpl : public torch::nn::Module {
 public:
  explicit AvatarPoserNetImpl(const ModelConfig& cfg);
  // x [B, T, input_dim] -> [B, T, out] for the all-frames variants (streaming, gru), else
  // [B, out] (last frame). A VAE draws no latent here (z = 0, the prior's mean).
  torch::Tensor forward(const torch::Tensor& x);
  // The last frame's output [B, out] for any variant.
  torch::Tensor ForwardLast(const torch::Tensor& x);
  // Paper variant without the last-frame fast path (for tests of the fast path).
  torch::Tensor ForwardFull(const torch::Tensor& x);
  // forward() for training: the VAE samples z from its posterior given the targets
  // [B, T, 132] and returns its KL divergence (undefined for the other variants).
  struct TrainOutput {
    torch::Tensor pred, kl;
  };
  TrainOutput ForwardTrain(const torch::Tensor& x, const torch::Tensor& targets);
  long long ParameterCount() const;
  const ModelConfig& config() const { return cfg_; }

  Linear linear_embedding{nullptr};
  Encoder transformer_encoder{nullptr};
  Gru gru{nullptr};
  Mlp condition_encoder{nullptr}, posterior_encoder{nullptr};
  Mlp stabilizer{nullptr}, joint_rotation_decoder{nullptr}, translation_decoder{nullptr};
  Mlp foot_contact_decoder{nullptr};

 private:
  // Hidden states [B, T, H] (all frames) or [B, H]; for the VAE [B, d_model + latent_dim].
  torch::Tensor Hidden(const torch::Tensor& x, bool all_frames, bool fast_last,
                       const torch::Tensor& targets, torch::Tensor* kl);
  // The output heads on hidden states h, with the input frames x they belong to.
  torch::Tensor Heads(const torch::Tensor& h, const torch::Tensor& x_frames);
  ModelConfig cfg_;
};
TORCH_MODULE(AvatarPoserNet);

// 6D (first two columns) -> rotation matrix by Gram-Schmidt: [..., 6] -> [..., 3, 3].
torch::Tensor SixDToMatrixTorch(const torch::Tensor& d);

// The "no Stabilizer" ablation's pelvis orientation: the tracked head's global rotation (6D)
// times the inverse of the predicted chain spine1 * spine2 * spine3 * neck * head (from the 126
// local 6D values of joints 1..21): [..., 6], [..., 126] -> [..., 6]. Runtime twin:
// PelvisFromHeadChain in runtime/network.cc.
torch::Tensor PelvisFromHeadTorch(const torch::Tensor& head6d, const torch::Tensor& local126);

// Differentiable FK on SMPL-22 with zero root translation (the root at its rest offset, as
// core ForwardKinematics with zero translation): local rotations [N, 22, 3, 3] -> positions
// [N, 22, 3]. The offsets come from ap::Smpl22().
class TorchFk {
 public:
  explicit TorchFk(torch::Device device);
  torch::Tensor Positions(const torch::Tensor& local_rot) const;

 private:
  torch::Tensor offsets_, offsets_f_;  // [22, 3], double and float
  std::vector<int> parents_;
};

struct LossParts {
  torch::Tensor total, ori, rot, fk;
  torch::Tensor contact, slide;  // foot_contacts only (slide: with w_slide and window > 1)
};
// pred [N, arch.output_dim()], target [N, 132]: w_ori L1(6D pelvis) + w_rot L1(21 x 6D) +
// w_fk L1(FK positions) (+ w_trans L1(pelvis - head position) with predict_translation). With
// `window` > 1 the N rows are N / window windows of consecutive frames, and w_vel adds the L1
// of the FK positions' frame-to-frame change against the ground truth's. With foot_contacts,
// `contacts` [N, 2] holds the ground truth's (0 or 1, left and right): w_contact times the
// binary cross-entropy of the contact logits, and w_slide times the mean distance a foot that
// stands in two consecutive frames slides between them, relative to the ground truth's, with the
// body under the head (metres per frame).
LossParts AvatarPoserLoss(const torch::Tensor& pred, const torch::Tensor& target,
                          const LossConfig& w, const TorchFk& fk, const ModelArch& arch,
                          int64_t window = 1, const torch::Tensor& contacts = {});

// Writes the model's parameters (and the training config as "__metadata__") to safetensors.
void ExportSafetensors(AvatarPoserNet& model, const TrainConfig& cfg, long long iteration,
                       const std::string& path, bool fp16);
// Loads parameters exported by ExportSafetensors into a model of the same configuration.
void LoadSafetensors(AvatarPoserNet& model, const std::string& path);

}  // namespace ap
