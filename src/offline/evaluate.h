// Evaluation of a pose method on a prepared test set, exactly as a live stream: every sequence
// is replayed frame by frame through the runtime pipeline (PoseEngine: features, growing
// windows at the start, head placement, IK), and scored with offline/metrics.h.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "offline/dataset.h"
#include "offline/metrics.h"
#include "runtime/pose_engine.h"

namespace ap {

// The tracker input of a prepared sequence: head, wrists (and pelvis) world poses, recovered
// from its features (6D rotations and positions), at times f / fps.
std::vector<TrackerFrame> TrackersFromSequence(const SequenceView& s, int num_trackers, double fps);

struct EvalResult {
  std::vector<SequenceMetrics> sequences;
  SequenceMetrics mean;
  double seconds = 0;       // wall time of the run
  double us_per_frame = 0;  // engine time per model frame (all threads' work / frames)
};

// Makes a fresh engine per sequence (called from several threads at once).
using EngineFactory = std::function<std::unique_ptr<PoseEngine>()>;

EvalResult Evaluate(const EngineFactory& make_engine, const Dataset& data, int threads = 2,
                    std::size_t max_sequences = 0, bool progress = false);

// The JSON of PROTOCOLS.md's keys (mpjre_deg, mpjpe_cm, ..., n_sequences, n_frames) for the mean,
// plus "per_sequence".
std::string EvalJson(const EvalResult& r, bool per_sequence = true);
// A fixed-width text table: one row per sequence (when asked) and the mean.
std::string EvalTable(const EvalResult& r, bool per_sequence);

}  // namespace ap
