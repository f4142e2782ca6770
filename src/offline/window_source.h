// The trainer's view of a dataset: a source of training windows. The prepared-dataset sampler
// (offline/dataset.h) implements it for real data; tests implement it with synthetic motion.
// Kept free of libtorch so data code and trainer meet at plain float arrays.
#pragma once

#include <cstdint>

namespace ap {

class WindowSource {
 public:
  virtual ~WindowSource() = default;
  // Tracker features per frame: 54 for head + two wrists, 72 with the pelvis tracker.
  virtual int feature_dim() const = 0;
  // Fills windows number `first` .. `first + batch - 1` of the source's endless stream of random
  // windows of `window` consecutive frames, row-major:
  //   features[b][t][feature_dim()]  tracker features (avatarposer-facts.md layout)
  //   targets[b][t][132]             6D pelvis global orientation, then 21 x 6D local rotations
  //   contacts[b][t][2]              when not null: 1 where the ground truth's left / right foot
  //                                  stands (FootStands, offline/metrics.h), else 0
  // The frame the paper's model predicts is t = window - 1; the streaming variant uses all t.
  // Window k depends only on the source (its data, options and seed) and k, never on what was
  // drawn before: data-parallel ranks each fill their own slice of a batch, and a resumed run
  // (of any world size) draws the windows its iteration names.
  virtual void Sample(std::uint64_t first, int batch, int window, float* features, float* targets,
                      float* contacts = nullptr) = 0;
};

// The seed of window k's random generator in a stream seeded by `seed` (SplitMix64 of both, so
// neighbouring windows and seeds draw unrelated numbers).
inline std::uint64_t WindowSeed(std::uint64_t seed, std::uint64_t k) {
  const auto mix = [](std::uint64_t z) {
    z += 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  return mix(mix(seed) ^ k);
}

}  // namespace ap
