// The engine flags shared by run, serve and eval: --ik (on = analytic, off, adam, lm),
// --smoothing (model: the weights file's own output filter, off, or MIN_HZ,BETA[,D_CUTOFF_HZ])
// --floor (on: the feet kept at or above the floor at y = 0, with --ik on; plant: also held
// while they stand; off) and --precision
// (the network's: auto, f32, bf16 or int8; docs/runtime.md "Precisions").
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "runtime/network.h"
#include "runtime/pose_engine.h"

namespace ap::tool {

// The weights file run, eval and serve use without --model: models/avatarposer.safetensors of
// the working folder, else the source tree's.
std::string DefaultModel();

struct EngineFlags {
  std::string ik = "on", smoothing = "model", floor = "on", precision = "auto";
  // Adds --ik (described by ik_help), --smoothing, --floor and --precision.
  void Add(CLI::App& app, const std::string& ik_help = "on (analytic), off, adam or lm");
  // Throws ap::Error naming the flag and the value when one is not understood.
  EngineOptions Options() const;
  // The network's load options (--precision).
  LoadOptions Load() const;
};

}  // namespace ap::tool
