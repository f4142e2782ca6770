// The real-time pose pipeline of the paper: raw tracker poses at any rate -> calibration (device
// to joint, the user's size to SMPL's) -> resampled to the model rate -> tracker features
// (runtime/features.h, the same code as dataset preparation) -> a per-frame pose model (the
// network, or a baseline) -> output filter -> FK -> global translation from the tracked head ->
// arm IK onto the tracked wrists -> back to the user's size. Bad input is handled, never crashed
// on: non-finite or zero quaternions, non-finite positions or ones beyond kMaxTrackerDistance (the
// tracker counts as lost), non-unit quaternions (normalised), timestamps that go backwards
// (dropped) or are not finite or too large (dropped), lost tracking (the last pose is held, then
// eased back when tracking returns), long gaps and clock jumps either way (the stream restarts).
#pragma once

#include <array>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/motion.h"
#include "core/rotation.h"
#include "runtime/calibration.h"
#include "runtime/features.h"
#include "runtime/ik.h"
#include "runtime/smoothing.h"
#include "runtime/tracking.h"

namespace ap {

// A per-frame pose model: features of one model frame in, 132 targets (6D pelvis global
// orientation, 21 x 6D local rotations) out, then, for a model with output_dim() 135 or 137, the
// pelvis position minus the head position (world, metres), which then places the body instead
// of the head, and for one with output_dim() 134 or 137 the feet's contact logits (left, right),
// which then plant the feet (EngineOptions::foot_plant). It keeps whatever history it needs (the
// network's window of 40 frames, a GRU's state); Reset starts a new stream (growing windows).
// smoothing() is the output filter the model asks for (the trained network's, from its weights
// file; none for the baselines). What a model's output_dim() holds beyond the 132 targets (the
// sizes tell: 3 or 2 more each).
inline bool OutputsTranslation(int output_dim) { return output_dim == 135 || output_dim == 137; }
inline bool OutputsFootContacts(int output_dim) { return output_dim == 134 || output_dim == 137; }

class FrameModel {
 public:
  static constexpr int kMaxOutputDim = 137;
  virtual ~FrameModel() = default;
  virtual int num_trackers() const = 0;
  virtual int output_dim() const { return 132; }
  virtual SmoothingParams smoothing() const { return {}; }
  virtual void Reset() = 0;
  virtual void Push(const float* features, float* out132) = 0;
};

struct EngineOptions {
  double model_fps = 60.0;
  bool ik = true;
  IkMethod ik_method = IkMethod::kAnalytic;
  bool ik_wrist_rotation = false;  // also set the wrists' global orientation to the tracked one
  // Keep the feet at or above the floor at y = floor_y (FloorIkJob, after the arm IK). Off by
  // default: it needs the floor's height in the input frame (0 for an OpenXR STAGE space, or
  // after calibration).
  bool floor_ik = false;
  double floor_y = 0.0;  // the floor's height in the input frame, within +-kMaxTrackerDistance
  // With floor_ik: also plant the feet while they stand (FootPlantJob: held where they landed
  // until the pose lifts or carries them away), so they do not slide.
  bool foot_plant = false;
  // FootPlantJob::anchor_follow_s: a held foot eases toward the pose's over this time (chosen on
  // the validation takes: as much position error as --floor on, less skating; docs/ik.md).
  double plant_follow_s = 0.5;
  // Four-input models: place the body by the tracked pelvis (SpineIkJob, before the arm IK), so
  // the pelvis sits on its tracker and the spine bends to reach the tracked head. A lost pelvis
  // tracker hands the placement back to the head over ease_s, and a returning one takes it again.
  bool pelvis_ik = true;
  double ease_s = 0.25;  // a tracker that returns is blended in over this time
  // No input for longer than this restarts the stream, as does a clock that jumps back by more
  // than this (a restarted client; a smaller step back is dropped).
  double reset_gap_s = 2.0;
  // The output filter (runtime/smoothing.h); unset: the model's own (FrameModel::smoothing()).
  std::optional<SmoothingParams> smoothing;
  // How the trackers relate to the body (runtime/calibration.h). Unset: they are the joints'
  // poses of an SMPL-sized user. Set: they are device poses (headset, controllers) of a user of
  // the calibration's size; the engine turns them into the joints', scales them to SMPL's size
  // about the floor, and scales each body back to the user's. Its floor_height is floor_y.
  std::optional<Calibration> calibration;
};

// The farthest a tracker can be from the origin, metres, on any axis: samples beyond it (a
// device far outside any play space, or garbage) count as lost.
constexpr double kMaxTrackerDistance = 1e4;

// The largest |timestamp| the engine takes, seconds (317 years: Unix times fit, and the model
// clock still resolves 2 microseconds there). Frames beyond it are dropped and counted.
constexpr double kMaxEngineTime = 1e10;

struct EngineStats {
  long frames_in = 0, model_frames = 0;
  long dropped_backwards = 0;  // timestamps not after the previous frame's (by up to the gap)
  long dropped_bad_time = 0;   // timestamps not finite or beyond kMaxEngineTime
  long invalid_samples = 0;    // tracker samples that were lost, non-finite or zero
  long renormalised = 0;       // quaternions that were not of unit length
  long resets = 0;             // stream restarts after long gaps or clock jumps
};

// Makes a fresh per-frame model for one stream (a user, an evaluated sequence); may be called
// from several threads at once.
using FrameModelFactory = std::function<std::unique_ptr<FrameModel>()>;

class PoseEngine {
 public:
  PoseEngine(std::unique_ptr<FrameModel> model, EngineOptions options = {});

  // Pushes one input frame; model frames are produced at the model rate up to its time.
  // Returns how many were produced (their bodies are in produced()).
  int Push(const TrackerFrame& frame);
  // The most recent body (valid after the first Push).
  const BodyPose& pose() const { return pose_; }
  const std::vector<BodyPose>& produced() const { return produced_; }
  bool has_pose() const { return stats_.model_frames > 0; }
  const EngineStats& stats() const { return stats_; }
  const EngineOptions& options() const { return options_; }
  int num_trackers() const { return model_->num_trackers(); }
  // The output filter in use (EngineOptions::smoothing, or the model's own).
  const SmoothingParams& smoothing() const { return smoothing_; }
  void Reset();

  // The calibration in use (EngineOptions::calibration; nullopt: joint poses, SMPL size).
  const std::optional<Calibration>& calibration() const { return calibration_; }
  // Replaces it (floor_height becomes floor_y) and restarts the stream.
  void SetCalibration(const std::optional<Calibration>& calibration);
  // Starts a T-pose capture: input frames over the next `seconds` (by their timestamps) are
  // captured while the user stands in a T-pose, palms down, and produce no bodies; then
  // CalibrateFromTPoseCapture measures the device rotations and the user's size from them,
  // starting from the calibration in use (or Calibration::JointPoses()), and the stream
  // restarts. A failed capture keeps the calibration as it was (tpose() says why). Throws
  // ap::Error for seconds outside (0, 60].
  void BeginTPoseCapture(double seconds);
  enum class TPoseState { kNone, kCapturing, kDone, kFailed };
  struct TPose {
    TPoseState state = TPoseState::kNone;
    int frames = 0;       // frames captured (so far)
    std::string message;  // what the last capture measured, or why it failed
  };
  const TPose& tpose() const { return tpose_; }

  // Push in two halves, for batching many engines' models (EngineGroup): BeginPush does all of
  // Push up to the model and returns the model frames due; for k = 0, 1, ... in order, the
  // caller runs this engine's model on PendingFeatures(k) and hands its outputs to
  // CompleteTick(k, out), which finishes that frame (filter, FK, IK) into produced().
  // Push(frame) is exactly this with model() as the model.
  int BeginPush(const TrackerFrame& frame);
  const float* PendingFeatures(int k) const;
  void CompleteTick(int k, const float* model_out);
  FrameModel& model() { return *model_; }

 private:
  struct Held {
    TrackerSample pose;  // what the engine uses for this tracker now
    bool have = false, lost = false;
    double ease_start = -1;   // time tracking returned (easing while < ease_s ago)
    TrackerSample ease_from;  // the held pose easing starts from
  };
  // A model frame between BeginPush and CompleteTick: its time, tracker poses and features.
  struct PendingTick {
    double t = 0;
    std::array<TrackerPose, 4> cur;
    bool tracking = true;
    bool pelvis_tracked = false;  // a four-input model's pelvis tracker is tracked (or easing)
    float features[18 * 4] = {};
  };
  void UseCalibration(const std::optional<Calibration>& calibration);
  void Sanitize(TrackerFrame* frame);
  // Takes a frame into the T-pose capture; true while it goes on (the frame is used up).
  bool CaptureTPose(const TrackerFrame& frame);
  void BeginTick(double t, const std::array<TrackerSample, 4>& trackers);

  std::unique_ptr<FrameModel> model_;
  EngineOptions options_;
  std::optional<Calibration> calibration_;
  double model_floor_y_ = 0;  // the floor in the model's frame (after the calibration)
  TPose tpose_;
  double tpose_seconds_ = 0;
  std::vector<TrackerFrame> tpose_frames_;
  SmoothingParams smoothing_;
  OutputSmoother smoother_;
  FootPlantState plant_;
  double pelvis_weight_ = -1;  // how far the tracked pelvis places the body (0-1; < 0: not yet)
  EngineStats stats_;
  std::array<Held, 4> held_;
  bool started_ = false;
  TrackerFrame last_in_;     // the previous accepted (sanitised) input frame
  double stream_start_ = 0;  // time of the stream's first model frame
  double next_tick_ = 0;     // time of the next model frame
  long ticks_ = 0;
  std::array<TrackerSample, 4> prev_tick_;  // tracker poses of the previous model frame
  bool have_prev_tick_ = false;
  BodyPose pose_;
  std::vector<BodyPose> produced_;
  std::vector<PendingTick> pending_;
};

// Appends a body as the next frame of an SMPL-22 motion (its skeleton Smpl22()): the local
// rotations, the pelvis at its world position, the other joints at the skeleton's offsets.
void AppendBodyFrame(const BodyPose& body, Motion* motion);

}  // namespace ap
