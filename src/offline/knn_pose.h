// The KNN baseline (CoolMoves, Ahuja et al. 2021): a database of training frames, each with a
// query vector of the tracker poses at a few past frames, made invariant to horizontal position
// and heading, and the frame's 132 targets with the pelvis orientation in the head's heading
// frame. A pose is the inverse-distance blend of the k nearest entries, turned back to the
// query's heading. The search is a brute force: one matrix-vector product of the query against
// the whole database with the runtime's packed kernels (runtime/kernels.h), then a partial sort.
// docs/baselines.md describes the features and the measured query time.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "offline/dataset.h"
#include "runtime/features.h"
#include "runtime/kernels.h"
#include "runtime/pose_engine.h"

namespace ap {

// The frames a query stacks: t - lag for each lag, clamped at the start of the sequence.
constexpr std::array<int, 5> kKnnLags = {0, 8, 16, 24, 32};
// Per stacked frame: head height; head horizontal offset from the current head (2); both wrists
// from that frame's head (6); head and wrist rotations (3 x 6D). All directions are in the
// current head's heading frame (a rotation about +Y), so the vector does not change when the
// whole motion is turned about +Y or shifted along the floor.
constexpr int kKnnFrameDim = 27;
constexpr int kKnnQueryDim = kKnnFrameDim * static_cast<int>(kKnnLags.size());

// The query vector from the tracker features (three trackers, runtime/features.h) of the
// stacked frames: frames[i] holds the features of frame t - kKnnLags[i]. Returns the current
// head's heading (HeadingAngle, radians about +Y).
double KnnQueryVector(const std::array<const float*, kKnnLags.size()>& frames, float* out);

struct KnnNeighbour {
  float distance2 = 0;  // squared Euclidean distance of the query vectors
  std::size_t index = 0;
};

class KnnDatabase {
 public:
  // queries: n x kKnnQueryDim; targets: n x 132 with the pelvis orientation in the heading
  // frame of the entry's head. Throws ap::Error when empty or the sizes disagree.
  KnnDatabase(const std::vector<float>& queries, std::vector<float> targets);
  // The entries of every stride-th frame of the chosen sequences of a prepared set with three
  // trackers (the stacked frames come from every frame: the stride thins the entries only),
  // appended to queries and targets in the constructor's layout.
  static void Entries(const Dataset& data, const std::vector<std::size_t>& sequences, int stride,
                      std::vector<float>* queries, std::vector<float>* targets);
  // A database of those entries.
  static std::shared_ptr<const KnnDatabase> Build(const Dataset& data,
                                                  const std::vector<std::size_t>& sequences,
                                                  int stride);
  // A dataset spec, "PATH" or "PATH#train" / "PATH#val" (the trainer's split, LoadDatasetPart).
  static std::shared_ptr<const KnnDatabase> Load(const std::string& spec, int stride);

  std::size_t size() const { return targets_.size() / kTargetDim; }
  const float* targets(std::size_t i) const { return targets_.data() + i * kTargetDim; }
  // Squared distances from q to every entry: ||q||^2 - 2 q.d + ||d||^2, clamped at 0.
  // `out` has size() floats.
  void Distances(const float* q, float* out) const;
  // The k nearest entries (k >= 1; fewer when the database is smaller), nearest first.
  // `scratch` has size() floats. Throws ap::Error for k < 1.
  void Nearest(const float* q, int k, float* scratch, std::vector<KnnNeighbour>* out) const;

 private:
  kernels::PackedLinear packed_;  // the query vectors, with bias -||d||^2 / 2
  std::vector<float> targets_;
};

// The database stride of `avatarposer eval --method knn`: on P1's training set (710k frames,
// 23k entries) one query costs about 0.3 ms on one core (bench/bench_knn.cc).
constexpr int kKnnDefaultStride = 32;

struct KnnOptions {
  int k = 8;
  // Inverse-distance weights 1 / (distance + epsilon): an exact match dominates.
  float epsilon = 1e-4f;
};

// The pose model: keeps the last kKnnLags.back() + 1 frames of features; Reset starts a new
// stream (the stacked frames are clamped at its first frame). Many models share one database.
class KnnPoseModel : public FrameModel {
 public:
  // Throws ap::Error for a null database or k < 1.
  KnnPoseModel(std::shared_ptr<const KnnDatabase> db, const KnnOptions& options = {});
  int num_trackers() const override { return 3; }
  void Reset() override { frames_ = 0; }
  void Push(const float* features, float* out132) override;
  // The neighbours of the last Push.
  const std::vector<KnnNeighbour>& neighbours() const { return neighbours_; }

 private:
  static constexpr int kHistory = kKnnLags.back() + 1;
  std::shared_ptr<const KnnDatabase> db_;
  KnnOptions options_;
  std::vector<float> history_;  // ring of kHistory x 54 features
  long frames_ = 0;
  std::vector<float> query_, scratch_;
  std::vector<KnnNeighbour> neighbours_;
};

}  // namespace ap
