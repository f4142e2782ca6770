// The engine flags shared by run, serve and eval: --ik (on = analytic, off, adam, lm),
// --smoothing (model: the weights file's own output filter, off, or MIN_HZ,BETA[,D_CUTOFF_HZ])
// and --floor (on: the feet kept at or above the floor at y = 0, with --ik on; off).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "runtime/pose_engine.h"

namespace ap::tool {

struct EngineFlags {
  std::string ik = "on", smoothing = "model", floor = "on";
  // Adds --ik (described by ik_help), --smoothing and --floor.
  void Add(CLI::App& app, const std::string& ik_help = "on (analytic), off, adam or lm");
  // Throws ap::Error naming the flag and the value when one is not understood.
  EngineOptions Options() const;
};

}  // namespace ap::tool
