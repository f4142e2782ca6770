// The trained network as the pose engine's per-frame model: a PoseNetwork stream behind the
// FrameModel interface, so the runtime, `avatarposer run` and `avatarposer eval` drive it alike.
#pragma once

#include <memory>
#include <string>

#include "runtime/network.h"
#include "runtime/pose_engine.h"

namespace ap {

class NetworkFrameModel : public FrameModel {
 public:
  explicit NetworkFrameModel(const PoseNetwork& net, StreamMode mode = StreamMode::kAuto);
  int num_trackers() const override { return num_trackers_; }
  int output_dim() const override { return output_dim_; }
  SmoothingParams smoothing() const override { return smoothing_; }
  void Reset() override { stream_.Reset(); }
  void Push(const float* features, float* out132) override { stream_.Push(features, out132); }
  PoseNetwork::Stream& stream() { return stream_; }  // for batched steps (EngineGroup)

 private:
  PoseNetwork::Stream stream_;
  int num_trackers_, output_dim_;
  SmoothingParams smoothing_;
};

// Loads a weights file (safetensors, docs/weights-format.md) and builds the engine on it.
std::unique_ptr<PoseEngine> MakeNetworkEngine(const std::string& weights_path,
                                              const EngineOptions& options = {},
                                              const LoadOptions& load = {});

}  // namespace ap
