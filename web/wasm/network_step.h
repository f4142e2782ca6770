// The time of one streaming step of the network (PoseNetwork::Stream::Push with a full window,
// the weights file's own stream mode), measured the same way in the WebAssembly module
// (web_api.cc, for bench.mjs) and natively (network_step_main.cc, for make bench); and natively
// the whole engine's frame on bench.mjs's trackers.
#pragma once

#include <optional>
#include <string>

#include "runtime/kernels.h"

namespace ap {
namespace web {

// Loads `weights` at `precision` (unset: the file's), pushes 40 frames of fixed features, then
// times 5 rounds of `steps` more; the mean seconds per step of the fastest round (the work of
// other processes on a loaded machine slows rounds, not the code). Throws ap::Error for a bad
// file or steps < 1.
double TimeNetworkStep(const std::string& weights, std::optional<kernels::Precision> precision,
                       int steps);

// The C API's push and get_pose per model frame (ap_precision `precision`, the other options
// default) on bench.mjs's swinging trackers at 60 Hz: 100 frames, then 5 rounds of `steps`, the
// fastest round's mean.
double TimeEngineFrame(const std::string& weights, int precision, int steps);

}  // namespace web
}  // namespace ap
