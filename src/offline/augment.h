// Training-window augmentations that remake a window's tracker poses, for users and devices the
// takes never show: playback speed and body proportions (the window re-made by FK from the
// ground-truth rotations on a resampled clock and a scaled skeleton), and what real devices add
// to a pose (a controller held off the wrist, noise, dropouts that the runtime holds). The
// window sampler (offline/dataset.h) draws their parameters; the features are then made by the
// one feature code (runtime/features.h).
#pragma once

#include <cstddef>
#include <random>
#include <vector>

#include "core/skeleton.h"
#include "runtime/features.h"

namespace ap {

struct SequenceView;

// A body's proportions relative to SMPL-22's: every bone times `stature`, then the arm bones
// (shoulder -> elbow -> wrist) times `arms` and the lower body (the hips, legs and feet, and the
// pelvis's height and path with them) times `legs`.
struct BodyProportions {
  double stature = 1, arms = 1, legs = 1;
};
Skeleton ScaledSmpl22(const BodyProportions& p);
// The stature factor of a person `stature_m` tall: the ratio of head-joint heights
// (UserSizeFromStature, runtime/calibration.h) to SMPL-22's.
double StatureFactor(double stature_m);

// Re-makes frames 0..frames of a window from the sequence's ground truth: frame f is the
// sequence at time t0 + (f - 1) * speed (in frames; rotations slerped, the root interpolated
// linearly), posed on SMPL-22 scaled by `body` (the pelvis path scaled with the lower body).
// `poses` receives (frames + 1) x num_trackers tracker poses, frame 0 being the one before the
// window (for the velocities), and `targets` frames x 132 for frames 1..frames. Needs
// t0 - speed >= 0 and t0 + (frames - 1) * speed <= s.frames - 1 (else ap::Error).
void SynthesizeWindow(const SequenceView& s, double t0, double speed, const BodyProportions& body,
                      int num_trackers, std::size_t frames, TrackerPose* poses, float* targets);

// The tracker poses that a sequence's stored features hold, frames start - 1 .. start + frames
// - 1 ((frames + 1) x num_trackers; start 0 repeats frame 0, as the stored zero velocities do).
void PosesFromFeatures(const SequenceView& s, int num_trackers, std::size_t start,
                       std::size_t frames, TrackerPose* poses);

// Features (frames x FeatureDim) of poses laid out as above: frame f from poses f + 1 and f.
void FeaturesFromPoses(const TrackerPose* poses, std::size_t frames, int num_trackers,
                       float* features);

// What a device adds, drawn per window and tracker (offset, dropout) or per frame (noise).
struct DeviceNoise {
  double max_offset_m = 0;     // held offset: a constant shift in the tracker's frame, length
  double max_offset_deg = 0;   // uniform in [0, max], and a constant turn of up to max degrees
  double noise_m = 0;          // per-frame Gaussian position noise, standard deviation per axis
  double noise_deg = 0;        // per-frame Gaussian rotation noise, standard deviation per axis
  double dropout = 0;          // probability that a tracker loses tracking in a window ...
  int max_dropout_frames = 0;  // ... for 1..max frames, held at its last pose (as the engine does)
  bool any() const {
    return max_offset_m > 0 || max_offset_deg > 0 || noise_m > 0 || noise_deg > 0 ||
           (dropout > 0 && max_dropout_frames > 0);
  }
};
// Applies them in place to (frames + 1) x num_trackers poses (frame 0: the previous frame).
void PerturbTrackers(const DeviceNoise& d, std::size_t frames, int num_trackers,
                     std::mt19937_64& rng, TrackerPose* poses);

}  // namespace ap
