// The pose methods the commands offer, each made from one description (docs/baselines.md):
// the trained network of a weights file, the procedural IK-only baseline and the KNN baseline
// over a prepared training set. `run`, `eval`, `smooth` and `serve` build theirs here, so a
// method means the same in every command.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "offline/knn_pose.h"
#include "runtime/engine_group.h"
#include "runtime/network.h"
#include "runtime/pose_engine.h"

namespace ap {

enum class MethodKind { kNetwork, kIkOnly, kKnn };

// "network", "ik-only", "knn".
const char* MethodName(MethodKind kind);
// False (and *kind untouched) for a name that is none of them.
bool ParseMethod(const std::string& name, MethodKind* kind);
// Every method's name, in MethodKind order (for a command's --method choices).
std::vector<std::string> MethodNames();

struct MethodOptions {
  MethodKind kind = MethodKind::kNetwork;
  std::string model;  // kNetwork: the weights file (safetensors)
  LoadOptions load;   // kNetwork: the precision of its products
  // kKnn: the training set, "PATH#train" (KnnDatabase::Load), every knn_stride-th frame.
  std::string knn_data;
  int knn_stride = kKnnDefaultStride;
  KnnOptions knn;
};

// A method ready to run: a factory of per-stream models (each stream, user or evaluated
// sequence gets its own; the factory may be called from several threads at once).
struct PoseMethod {
  MethodKind kind = MethodKind::kNetwork;
  std::string label;        // what the results name it by: the weights file, else the method
  std::string description;  // one line on what was loaded, for the commands to print
  int num_trackers = 3;
  std::shared_ptr<const PoseNetwork> network;  // kNetwork only
  FrameModelFactory make;
};

// Loads what the method needs. Throws ap::Error saying what is missing or wrong: no weights
// file for the network, no training set for KNN, a file that cannot be read, bad KNN options.
PoseMethod MakePoseMethod(const MethodOptions& options);

// One stream's engine on the method (the IK-only model runs at options.model_fps).
std::unique_ptr<PoseEngine> MakeEngine(const PoseMethod& method, const EngineOptions& options);

// Engines for up to max_users users: batched on the network (one matrix product per layer for
// all users with a frame due), one by one for the baselines. Throws ap::Error for max_users
// outside 1..65536.
std::unique_ptr<EngineGroup> MakeEngineGroup(const PoseMethod& method, int max_users,
                                             const EngineOptions& options);

}  // namespace ap
