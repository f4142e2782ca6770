// The trainer's view of a dataset: a source of training windows. The prepared-dataset sampler
// (offline/dataset.h) implements it for real data; tests implement it with synthetic motion.
// Kept free of libtorch so data code and trainer meet at plain float arrays.
#pragma once

#include <string>

namespace ap {

class WindowSource {
 public:
  virtual ~WindowSource() = default;
  // Tracker features per frame: 54 for head + two wrists, 72 with the pelvis tracker.
  virtual int feature_dim() const = 0;
  // Fills `batch` random windows of `window` consecutive frames, row-major:
  //   features[b][t][feature_dim()]  tracker features (avatarposer-facts.md layout)
  //   targets[b][t][132]             6D pelvis global orientation, then 21 x 6D local rotations
  // The frame the paper's model predicts is t = window - 1; the streaming variant uses all t.
  virtual void Sample(int batch, int window, float* features, float* targets) = 0;
  // The random state, so a resumed run continues with the same windows.
  virtual std::string SaveState() const = 0;
  virtual void LoadState(const std::string& state) = 0;
};

}  // namespace ap
