// The flags shared by run, serve and eval: the method (--method network, ik-only or knn, its
// --model or --knn-data, offline/pose_method.h) and the engine's: --ik (on = analytic, off, adam,
// lm),
// --smoothing (model: the weights file's own output filter, off, or MIN_HZ,BETA[,D_CUTOFF_HZ])
// --floor (on: the feet kept at or above the floor at y = 0, with --ik on; plant: also held
// while they stand; off), --pelvis (four-input models: on, the body placed by the tracked
// pelvis; off) and --precision
// (the network's: auto, f32, bf16 or int8; docs/runtime.md "Precisions").
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "offline/pose_method.h"
#include "runtime/network.h"
#include "runtime/pose_engine.h"

namespace ap::tool {

// The weights file run, eval and serve use without --model: models/avatarposer.safetensors of
// the working folder, else the installed one (PREFIX/share/avatarposer/models beside
// PREFIX/bin/avatarposer), else the source tree's.
std::string DefaultModel();

struct MethodFlags {
  std::string method = "network", model = DefaultModel(), knn_data;
  int knn_k = KnnOptions{}.k, knn_stride = kKnnDefaultStride;
  // Adds --method, --model, --knn-data, --knn-k and --knn-stride.
  void Add(CLI::App& app);
  // The method's description; throws UsageError for a method without what it needs.
  MethodOptions Options(const LoadOptions& load) const;
};

struct EngineFlags {
  std::string ik = "on", smoothing = "model", floor = "on", pelvis = "on", precision = "auto";
  double plant_follow_s = EngineOptions{}.plant_follow_s;  // --plant-follow
  // Adds --ik (described by ik_help), --smoothing, --floor, --pelvis and --precision.
  void Add(CLI::App& app, const std::string& ik_help = "on (analytic), off, adam or lm");
  // Throws ap::Error naming the flag and the value when one is not understood.
  EngineOptions Options() const;
  // The network's load options (--precision).
  LoadOptions Load() const;
};

}  // namespace ap::tool
