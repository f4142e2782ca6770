// Evaluation of a pose method on a prepared test set, exactly as a live stream: every sequence
// is replayed frame by frame through the runtime pipeline (PoseEngine: features, growing
// windows at the start, head placement, IK), and scored with offline/metrics.h. Several passes
// (e.g. without and with IK) share one run of the method: its outputs are recorded in the first
// pass and replayed in the others, which then cost only forward kinematics and IK.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "offline/dataset.h"
#include "offline/metrics.h"
#include "runtime/pose_engine.h"

namespace ap {

// The tracker input of a prepared sequence: head, wrists (and pelvis) world poses, recovered
// from its features (6D rotations and positions), at times f / fps.
std::vector<TrackerFrame> TrackersFromSequence(const SequenceView& s, int num_trackers, double fps);

// The leaf-tracker twist of EvalOptions::twist_deg applied to tracker frames and to the ground
// truth's local rotations (axis-angle, frames x 22), in place.
void TwistTrackerFrames(std::vector<TrackerFrame>* frames, std::vector<Vec3>* local_aa,
                        int num_trackers, double twist_deg);

struct EvalOptions {
  int threads = 2;
  std::vector<std::size_t> sequences;  // the dataset's sequences to score, in order (empty: all)
  std::size_t max_sequences = 0;       // 0: all (of `sequences`)
  bool progress = false;               // a counter on stderr
  std::string trace;                   // a sequence whose per-frame errors to keep ("": none)
  // Robustness test: twists leaf tracker i (head, wrists) about its bone by
  // twist_deg * sin(2 pi t / (3 + i) s), and the ground truth's joints with it (LeafTwist;
  // positions do not change). 0: the recorded inputs.
  double twist_deg = 0;
};

struct EvalResult {
  EngineOptions engine;  // the pass's options (IK on or off, IK method; smoothing: the one used)
  std::vector<SequenceMetrics> sequences;
  SequenceMetrics mean;
  std::optional<ErrorTrace> trace;  // of EvalOptions::trace
  double seconds = 0;               // wall time of the run (all passes)
  // Engine time per model frame (all threads' work / frames). The first pass runs the model;
  // the others replay its outputs, so theirs is the FK + IK cost alone.
  double us_per_frame = 0;
};

// One result per pass, in the order given. Throws ap::Error when the method's tracker count
// differs from the dataset's, when the trace sequence does not exist, when there is no sequence
// to score (or an index of `sequences` is out of range), or when a sequence fails.
std::vector<EvalResult> Evaluate(const FrameModelFactory& make_model,
                                 const std::vector<EngineOptions>& passes, const Dataset& data,
                                 const EvalOptions& options = {});

// PROTOCOLS.md's keys (mpjre_deg, mpjpe_cm, mpjve_cms, jitter, jitter_gt, hpe_cm, upe_cm, lpe_cm,
// rootpe_cm, foot_skate_cms, n_sequences, n_frames) for the mean, plus mpjre_geodesic_deg,
// us_per_frame, "ik", "smoothing" (the output filter used, SmoothingToString), "per_joint_mpjpe_cm"
// (22 values in SMPL-22 order, with "joints" naming them), "per_sequence" (when asked: the same
// scalar keys plus "name" per sequence) and "trace" (when kept: {"name", "fps", "mpjpe_cm": [...],
// "hpe_cm": [...]} per frame).
nlohmann::json EvalToJson(const EvalResult& r, bool per_sequence = true);
// The mean metrics of an EvalToJson object back: the scalar keys and n_frames (required) and
// per_joint_mpjpe_cm (when present; zeros otherwise). Throws ap::Error("where: no 'mpjpe_cm'")
// and the like for missing or non-numeric keys.
SequenceMetrics MetricsFromJson(const nlohmann::json& j, const std::string& where);
// A fixed-width text table: one row per sequence (when asked) and the mean.
std::string EvalTable(const EvalResult& r, bool per_sequence);

}  // namespace ap
