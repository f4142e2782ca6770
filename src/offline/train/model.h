// The AvatarPoser network, differentiable SMPL-22 FK and the training loss in libtorch.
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

class EncoderImpl : public torch::nn::Module {
 public:
  EncoderImpl(const ModelConfig& cfg);
  torch::nn::ModuleList layers;
};
TORCH_MODULE(Encoder);

class AvatarPoserNetImpl : public torch::nn::Module {
 public:
  explicit AvatarPoserNetImpl(const ModelConfig& cfg);
  // x [B, T, input_dim] -> paper: [B, 132] (last frame); streaming: [B, T, 132].
  torch::Tensor forward(const torch::Tensor& x);
  // The last frame's output [B, 132] for either variant.
  torch::Tensor ForwardLast(const torch::Tensor& x);
  // Paper variant without the last-frame fast path (for tests of the fast path).
  torch::Tensor ForwardFull(const torch::Tensor& x);
  long long ParameterCount() const;
  const ModelConfig& config() const { return cfg_; }

  Linear linear_embedding{nullptr};
  Encoder transformer_encoder{nullptr};
  Mlp stabilizer{nullptr}, joint_rotation_decoder{nullptr};

 private:
  torch::Tensor Run(const torch::Tensor& x, bool all_frames, bool fast_last);
  ModelConfig cfg_;
};
TORCH_MODULE(AvatarPoserNet);

// 6D (first two columns) -> rotation matrix by Gram-Schmidt: [..., 6] -> [..., 3, 3].
torch::Tensor SixDToMatrixTorch(const torch::Tensor& d);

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
};
// pred, target [N, 132]: w_ori L1(6D pelvis) + w_rot L1(21 x 6D) + w_fk L1(FK positions).
LossParts AvatarPoserLoss(const torch::Tensor& pred, const torch::Tensor& target,
                          const LossConfig& w, const TorchFk& fk);

// Writes the model's parameters (and the training config as "__metadata__") to safetensors.
void ExportSafetensors(AvatarPoserNet& model, const TrainConfig& cfg, long long iteration,
                       const std::string& path, bool fp16);
// Loads parameters exported by ExportSafetensors into a model of the same configuration.
void LoadSafetensors(AvatarPoserNet& model, const std::string& path);

}  // namespace ap
