// The AvatarPoser network at run time, in plain C++ (no libtorch): loads the safetensors weights
// the trainer exports (offline/train/model.h names, "__metadata__" config) and runs float32
// inference on one core, for a whole window (Forward) or frame by frame (Stream), reusing the
// work that stays valid from one frame to the next, for one user or many at once
// (StreamBatch), with the encoder's products in float32, bfloat16 or int8 (LoadOptions).
// docs/runtime.md describes what is reused and what each precision costs in accuracy.
//
// Network: linear embedding -> L post-norm encoder layers (self-attention, ReLU feed-forward,
// no positional encoding) -> at the last frame, Stabilizer (6) and pose decoder (126) MLPs.
// "paper": full self-attention over the window; "streaming": causal self-attention.
// The baselines of the evaluation share the heads: "gru" (LoBSTR-GRU: embedding -> L GRU
// layers run over the window from a zero state) and "vae" (VAE-HMD's decoder: the flattened
// window -> condition MLP -> heads on [condition, z = 0]). The ablations: no Stabilizer (the
// pelvis orientation from the tracked head through the predicted spine chain) and a regressed
// pelvis position relative to the head (3 more outputs).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "runtime/kernels.h"
#include "runtime/model_arch.h"
#include "runtime/smoothing.h"
#include "runtime/weights_metadata.h"

namespace ap {

class SafeTensors;
class SafeTensorsWriter;

// The architecture, and the output filter the weights file asks for (metadata "smoothing",
// chosen on validation for those weights; off when absent), which is not part of it.
struct NetworkConfig : ModelArch {
  SmoothingParams smoothing;
};

// How a Stream computes frame t (docs/runtime.md); the GRU and VAE always compute exactly
// Forward() on the last `window` frames (the GRU reuses its first layer's input projections):
//   kExactWindow: exactly Forward() on the last `window` frames (growing windows at the start).
//     Reuses the first layer's embeddings and Q/K/V of past frames (functions of one frame);
//     layers 2..L run over the whole window, the last layer for the newest frame only.
//   kLayerCache (streaming variant only): every layer's keys and values of past frames are
//     kept, the newest frame attends to the last `window` frames of each layer (sliding-window
//     causal attention). Identical to kExactWindow while fewer than `window` frames have been
//     pushed; after that the receptive field grows to L (window - 1) + 1 frames.
//   kAuto: kExactWindow for the paper model, kLayerCache for the streaming variant.
enum class StreamMode { kAuto, kExactWindow, kLayerCache };

// The precision of the encoder layers' matrix products (kernels::Precision; the embedding, the
// heads and the baselines' layers stay float32, and at int8 each layer's first feed-forward
// product is bf16). Unset: the weights file's metadata "precision" (kPrecisionKey,
// weights_metadata.h) when it has one, the precision its accuracy was checked at, if this CPU
// runs it fast (kernels::HasFastPrecision), else float32. The self-check (below) always runs in
// float32, before the weights are converted.
struct LoadOptions {
  std::optional<kernels::Precision> precision;
};

class PoseNetwork {
 public:
  struct Weights;  // the loaded, packed weights (network.cc)
  struct Scratch;
  class StreamBatch;
  // Outputs: 6D pelvis orientation + 21 x 6D local rotations (132), then, when the config
  // predicts the translation, the pelvis position minus the head position (world, metres), then,
  // when it predicts foot contacts, the left and right feet's contact logits.
  static constexpr int kMaxOutputDim = 137;
  int output_dim() const { return config().output_dim(); }

  // Reads and validates a safetensors file: throws ap::Error naming the file when it is missing
  // or truncated, a tensor is missing, unexpected, of the wrong shape or not finite, or the
  // configuration in "__metadata__" does not match the tensors.
  static PoseNetwork Load(const std::string& path, const LoadOptions& options = {});
  // The same from an already parsed file; `origin` names it in error messages.
  static PoseNetwork FromSafeTensors(const SafeTensors& st, const std::string& origin,
                                     const LoadOptions& options = {});

  // The self-check (metadata "self_check", docs/weights-format.md): the network's outputs on a
  // fixed probe window, stored when weights are written and compared when they are loaded (a
  // load error beyond kSelfCheckTolerance), so weights whose config, dtype or data changed
  // after export cannot run as a different network. SelfCheck() is the metadata text.
  std::vector<float> SelfCheckOutputs();
  std::string SelfCheck();

  // Copies share the (read-only) weights and get their own scratch buffers.
  PoseNetwork(const PoseNetwork& other);
  PoseNetwork& operator=(const PoseNetwork& other);
  PoseNetwork(PoseNetwork&&) noexcept;
  PoseNetwork& operator=(PoseNetwork&&) noexcept;
  ~PoseNetwork();

  const NetworkConfig& config() const;
  int input_dim() const { return config().input_dim; }
  int window() const { return config().window; }
  long long ParameterCount() const;
  kernels::Isa isa() const;
  kernels::Precision precision() const;  // of the encoder layers

  // `window` holds `frames` (1..window()) rows of input_dim() features, oldest first; writes
  // the last frame's output_dim() outputs. Uses this object's scratch: one call at a time per
  // object.
  void Forward(const float* window, int frames, float* out);

  // Matrix-product and attention FLOPs (multiply-add = 2) of Forward() on `frames` frames and
  // of one Stream step in `mode` with a full window.
  double ForwardFlops(int frames) const;
  double StreamStepFlops(StreamMode mode) const;

  // Per-frame inference with state; independent of the network object it came from (it holds
  // the weights), so streams may run on different threads. No allocation after construction
  // (at bf16 / int8, the kernels' per-thread buffer of converted activations grows during a
  // thread's first frame, kernels.h).
  class Stream {
   public:
    explicit Stream(const PoseNetwork& net, StreamMode mode = StreamMode::kAuto);
    Stream(Stream&&) noexcept;
    Stream& operator=(Stream&&) noexcept;
    ~Stream();
    // Pushes one frame's input_dim() features; writes that frame's output_dim() outputs.
    void Push(const float* features, float* out);
    void Reset();
    long long frames() const;  // pushed since the last Reset
    StreamMode mode() const;   // kExactWindow or kLayerCache (kAuto resolved)

    struct State;

   private:
    friend class StreamBatch;
    std::unique_ptr<State> s_;
  };
  Stream NewStream(StreamMode mode = StreamMode::kAuto) const { return Stream(*this, mode); }

  // One step of many streams of one network at once (a server animating many users): the
  // layer-cache streams' frames go through one matrix product per layer together, the others
  // (exact-window, GRU, VAE) one by one. The outputs are those of Push on each stream alone
  // (bit for bit with the AVX-512 kernels and at bf16 / int8; within float rounding with the
  // portable float32 kernels). Streams join, leave or Reset independently: a call takes any
  // set of distinct streams of this network. No allocation after construction (but for the
  // kernels' per-thread buffer, as for Stream).
  class StreamBatch {
   public:
    StreamBatch(const PoseNetwork& net, int max_streams);
    StreamBatch(StreamBatch&&) noexcept;
    StreamBatch& operator=(StreamBatch&&) noexcept;
    ~StreamBatch();
    int max_streams() const;
    // Pushes features[i] (input_dim() floats) into *streams[i] and writes its output_dim()
    // outputs to out[i], for i < n <= max_streams(). Throws ap::Error (pushing nothing) for a
    // null pointer, a stream of another network, or the same stream twice.
    void Push(Stream* const* streams, const float* const* features, float* const* out, int n);

    struct Buffers;

   private:
    std::shared_ptr<const Weights> w_;
    std::unique_ptr<Buffers> b_;
  };

 private:
  friend void AddSelfCheck(SafeTensorsWriter* w, const std::string& origin);
  PoseNetwork();
  static PoseNetwork Build(const SafeTensors& st, const std::string& origin, bool verify_self_check,
                           const LoadOptions& options = {});
  std::shared_ptr<const Weights> w_;
  std::unique_ptr<Scratch> scratch_;
};

// The largest |weight| a load accepts: trained weights are O(1), and below this bound no
// forward pass of a network within the size limits overflows float32.
constexpr double kMaxWeightMagnitude = 1e6;

// The self-check's tolerance (largest output difference, relative to the largest output when
// that is above 1): float32 kernels of different CPUs agree to ~1e-5.
constexpr double kSelfCheckTolerance = 1e-3;

// Computes and sets the self-check of the network in `w` (replacing any stale one); every
// writer of weights calls it last. Throws ap::Error when `w` does not hold a valid network.
void AddSelfCheck(SafeTensorsWriter* w, const std::string& origin);

// Rewrites a weights file with every tensor and metadata value kept, `metadata` set on top and
// a fresh self-check (`avatarposer seal`, `avatarposer smooth`); atomic, `out` may be `in`.
void RewriteWeights(const std::string& in, const std::string& out,
                    const WeightsMetadata& metadata = {});

}  // namespace ap
