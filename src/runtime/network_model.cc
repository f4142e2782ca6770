// NetworkFrameModel; see network_model.h.
#include "runtime/network_model.h"

#include "core/error.h"

namespace ap {

NetworkFrameModel::NetworkFrameModel(const PoseNetwork& net, StreamMode mode)
    : stream_(net, mode),
      num_trackers_(net.input_dim() / 18),
      output_dim_(net.output_dim()),
      smoothing_(net.config().smoothing) {
  if (net.input_dim() != 54 && net.input_dim() != 72)
    throw Error("network input has " + std::to_string(net.input_dim()) +
                " features; the engine supports 54 (3 trackers) or 72 (4 trackers)");
}

std::unique_ptr<PoseEngine> MakeNetworkEngine(const std::string& weights_path,
                                              const EngineOptions& options,
                                              const LoadOptions& load) {
  const PoseNetwork net = PoseNetwork::Load(weights_path, load);
  return std::make_unique<PoseEngine>(std::make_unique<NetworkFrameModel>(net), options);
}

}  // namespace ap
