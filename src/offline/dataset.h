// Prepared datasets: per sequence, at the model rate, the tracker features, the 132-D 6D
// targets, the ground-truth local rotations, root translation, joint positions and the head
// transform, in one binary file that loads with a single read (docs/dataset-format.md).
// Also the training-window sampler (random 40-frame windows with optional yaw / horizontal
// shift, mirroring, leaf-tracker twist, playback speed, body proportions and device noise) that the
// trainer reads through WindowSource, without copying the data.
#pragma once

#include <cstdint>
#include <istream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/motion.h"
#include "offline/augment.h"
#include "offline/window_source.h"

namespace ap {

// One sequence's arrays, row-major float32, `frames` rows each.
struct SequenceArrays {
  std::string name;
  std::size_t frames = 0;
  std::vector<float> features;   // frames x feature_dim
  std::vector<float> targets;    // frames x 132
  std::vector<float> local_aa;   // frames x 22 x 3: local rotations, axis-angle (AMASS "poses")
  std::vector<float> root;       // frames x 3: pelvis world position (FK translation)
  std::vector<float> positions;  // frames x 22 x 3: joint world positions
  std::vector<float> head;       // frames x 12: head world rotation (row-major 3x3), position
};

// Builds a sequence from an SMPL-22 motion already at the model rate.
SequenceArrays MakeSequence(const Motion& smpl_motion, const std::string& name, int num_trackers);

struct DatasetInfo {
  double fps = 60.0;
  int num_trackers = 3;
  std::string description;  // free text: source, split list, command
};

// Writes atomically (temp file, then rename): a failed write leaves an old file intact.
void WriteDataset(const std::string& path, const DatasetInfo& info,
                  const std::vector<SequenceArrays>& sequences);

// A pointer view of one sequence inside a loaded dataset.
struct SequenceView {
  std::string name;
  std::size_t frames = 0;
  const float* features = nullptr;
  const float* targets = nullptr;
  const float* local_aa = nullptr;
  const float* root = nullptr;
  const float* positions = nullptr;
  const float* head = nullptr;
};

class Dataset {
 public:
  // Maps the file read-only (processes that load one file share its pages); throws ap::Error
  // with the path on any inconsistency.
  static std::shared_ptr<const Dataset> Load(const std::string& path);
  // The same from the rest of a stream (from the magic on), read into memory; `where` names it in
  // error messages.
  static std::shared_ptr<const Dataset> Read(std::istream& in, const std::string& where);

  const DatasetInfo& info() const { return info_; }
  int feature_dim() const { return 18 * info_.num_trackers; }
  std::size_t size() const { return views_.size(); }
  const SequenceView& operator[](std::size_t i) const { return views_[i]; }
  std::size_t total_frames() const;

 private:
  static std::shared_ptr<const Dataset> FromBytes(std::shared_ptr<const char> bytes,
                                                  std::size_t size, const std::string& where);
  DatasetInfo info_;
  std::shared_ptr<const void> storage_;  // the mapping or buffer the views point into
  const float* data_ = nullptr;
  std::vector<SequenceView> views_;
};

// Deterministic split of sequences (given by their names) into (train, validation) indices:
// the round(val_fraction * n) sequences whose names hash lowest with `seed` go to validation.
// A take's side depends on its name and the other names, not on the order of the file, so a
// dataset rebuilt with its takes in another order splits the same way.
void SplitSequences(const std::vector<std::string>& names, double val_fraction, std::uint64_t seed,
                    std::vector<std::size_t>* train, std::vector<std::size_t>* val);

struct SamplerOptions {
  bool augment = true;       // random yaw about +Y and horizontal shift of the whole window
  double max_shift_m = 1.0;  // shift uniform in [-max, max] metres along x and z
  // With augment: each leaf tracker (head, wrists) twisted about its bone (TwistLeafTrackers)
  // by an angle uniform in [-max, max] degrees, drawn per tracker and window; 0: no twist.
  double max_twist_deg = 0.0;
  // ... and turning at a rate uniform in [-max, max] degrees per second over the window (the
  // angle above is then the one at the window's centre); 0: a constant twist.
  double max_twist_rate_dps = 0.0;
  // With augment: each window mirrored (MirrorFeatures, MirrorTargets) with probability 1/2.
  bool mirror = false;
  // With augment: playback speed uniform in [min, max] (the window re-made by SynthesizeWindow
  // on a resampled clock; a sequence too short for the drawn speed plays as fast as it fits).
  double min_speed = 1, max_speed = 1;
  // With augment: the body's stature uniform in [min, max] metres (0, 0: SMPL's own), its arms
  // and its lower body each times a factor uniform in [1 - r, 1 + r] (SynthesizeWindow).
  double min_stature_m = 0, max_stature_m = 0;
  double max_limb_ratio = 0;
  // With augment: held offsets, noise and dropouts of the devices (PerturbTrackers).
  DeviceNoise device;
  std::uint64_t seed = 1;  // window k draws from WindowSeed(seed, k)
};

// Random windows of consecutive frames from the chosen sequences; a sequence is drawn with
// probability proportional to the number of windows it holds (sequences shorter than the
// window are skipped).
class WindowSampler : public WindowSource {
 public:
  WindowSampler(std::shared_ptr<const Dataset> data, std::vector<std::size_t> sequences,
                SamplerOptions options);
  int feature_dim() const override { return data_->feature_dim(); }
  void Sample(std::uint64_t first, int batch, int window, float* features, float* targets,
              float* contacts = nullptr) override;

 private:
  // The speed, body and device augmentations: re-makes window x (features) and y (targets) of
  // sequence s from frame `start`, T frames, drawing from `rng`; nothing when they are off.
  // Returns the playback speed (frames of the sequence per window frame) and sets *t0 to the
  // sequence time of the window's first frame.
  double Remake(const SequenceView& s, std::size_t start, std::size_t T, std::mt19937_64& rng,
                float* x, float* y, double* t0);
  std::shared_ptr<const Dataset> data_;
  std::vector<std::size_t> sequences_;
  SamplerOptions options_;
};

// The sequences a dataset spec names: "PATH" (all of them) or "PATH#train" / "PATH#val" (the
// split of SplitSequences with val_fraction and seed). The trainer, the KNN database and eval
// split with kValidationFraction, so "#val" names the same takes for all three.
inline constexpr double kValidationFraction = 0.05;
struct DatasetPart {
  std::shared_ptr<const Dataset> data;
  std::vector<std::size_t> sequences;
};
DatasetPart LoadDatasetPart(const std::string& spec, double val_fraction, std::uint64_t split_seed);

// A window sampler over the sequences of LoadDatasetPart(spec, val_fraction, split_seed).
std::unique_ptr<WindowSource> MakeWindowSource(const std::string& spec, double val_fraction,
                                               std::uint64_t split_seed,
                                               const SamplerOptions& options);

}  // namespace ap
