// The KNN baseline; see knn_pose.h.
#include "offline/knn_pose.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "runtime/features.h"

namespace ap {

namespace {
constexpr int kTrackers = 3;
constexpr int kFeatureDim = FeatureDim(kTrackers);

Vec3 Load3(const float* p) { return Vec3(p[0], p[1], p[2]); }
void Store3(const Vec3& v, float* out) {
  for (int r = 0; r < 3; ++r) out[r] = static_cast<float>(v[r]);
}
}  // namespace

double KnnQueryVector(const std::array<const float*, kKnnLags.size()>& frames, float* out) {
  const float* now = frames[0];
  const Vec6 head_6d = Eigen::Map<const Eigen::Matrix<float, 6, 1>>(now).cast<double>();
  const double heading = HeadingAngle(SixDToMatrix(head_6d));
  const Mat3 inv = AxisRotation(1, -heading);
  const Vec3 head_now = Load3(now + 12 * kTrackers);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const float* x = frames[f];
    float* o = out + f * kKnnFrameDim;
    const Vec3 head = Load3(x + 12 * kTrackers);
    o[0] = static_cast<float>(head.y());
    const Vec3 offset = inv * (head - head_now);
    o[1] = static_cast<float>(offset.x());
    o[2] = static_cast<float>(offset.z());
    for (int w = 0; w < 2; ++w)
      Store3(inv * (Load3(x + 12 * kTrackers + 3 * (w + 1)) - head), o + 3 + 3 * w);
    // The 6D values are the matrix's first two columns: turning them turns the rotation.
    for (int c = 0; c < 2 * kTrackers; ++c) Store3(inv * Load3(x + 3 * c), o + 9 + 3 * c);
  }
  return heading;
}

KnnDatabase::KnnDatabase(const std::vector<float>& queries, std::vector<float> targets)
    : targets_(std::move(targets)) {
  if (queries.empty()) throw Error("KNN database: no entries");
  if (queries.size() % kKnnQueryDim != 0)
    throw Error("KNN database: " + std::to_string(queries.size()) +
                " query values are not a whole number of " + std::to_string(kKnnQueryDim) +
                "-value vectors");
  const std::size_t n = queries.size() / kKnnQueryDim;
  if (targets_.size() != n * kTargetDim)
    throw Error("KNN database: " + std::to_string(n) + " query vectors but " +
                std::to_string(targets_.size()) + " target values (expected " +
                std::to_string(n * kTargetDim) + ")");
  std::vector<float> bias(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Map<const Eigen::VectorXf> d(queries.data() + i * kKnnQueryDim, kKnnQueryDim);
    bias[i] = -0.5f * d.squaredNorm();
  }
  packed_.Pack(queries.data(), bias.data(), static_cast<int>(n), kKnnQueryDim,
               kernels::DefaultIsa());
}

void KnnDatabase::Entries(const Dataset& data, const std::vector<std::size_t>& sequences,
                          int stride, std::vector<float>* queries, std::vector<float>* targets) {
  if (stride < 1) throw Error("KNN database: the stride must be at least 1");
  if (data.info().num_trackers != kTrackers)
    throw Error("KNN database: the dataset has " + std::to_string(data.info().num_trackers) +
                " trackers (feature dim " + std::to_string(data.feature_dim()) +
                "), the KNN takes " + std::to_string(kTrackers) + " (feature dim " +
                std::to_string(kFeatureDim) + ")");
  for (std::size_t s : sequences) {
    if (s >= data.size())
      throw Error("KNN database: sequence " + std::to_string(s) + " of " +
                  std::to_string(data.size()));
    const SequenceView& v = data[s];
    for (std::size_t t = 0; t < v.frames; t += static_cast<std::size_t>(stride)) {
      std::array<const float*, kKnnLags.size()> frames;
      for (std::size_t i = 0; i < frames.size(); ++i) {
        const std::size_t lag = static_cast<std::size_t>(kKnnLags[i]);
        frames[i] = v.features + (t > lag ? t - lag : 0) * kFeatureDim;
      }
      queries->resize(queries->size() + kKnnQueryDim);
      const double heading =
          KnnQueryVector(frames, queries->data() + queries->size() - kKnnQueryDim);
      targets->insert(targets->end(), v.targets + t * kTargetDim, v.targets + (t + 1) * kTargetDim);
      TransformTargets(targets->data() + targets->size() - kTargetDim, 1,
                       AxisRotation(1, -heading));
    }
  }
}

std::shared_ptr<const KnnDatabase> KnnDatabase::Build(const Dataset& data,
                                                      const std::vector<std::size_t>& sequences,
                                                      int stride) {
  std::vector<float> queries, targets;
  Entries(data, sequences, stride, &queries, &targets);
  return std::make_shared<const KnnDatabase>(queries, std::move(targets));
}

std::shared_ptr<const KnnDatabase> KnnDatabase::Load(const std::string& spec, int stride) {
  const DatasetPart part = LoadDatasetPart(spec, kValidationFraction, 0);
  return Build(*part.data, part.sequences, stride);
}

void KnnDatabase::Distances(const float* q, float* out) const {
  const float q2 = Eigen::Map<const Eigen::VectorXf>(q, kKnnQueryDim).squaredNorm();
  const int n = static_cast<int>(size());
  kernels::Linear(q, kKnnQueryDim, 1, packed_, out, n, nullptr, 0, false);
  for (int i = 0; i < n; ++i) out[i] = std::max(0.f, q2 - 2 * out[i]);
}

void KnnDatabase::Nearest(const float* q, int k, float* scratch,
                          std::vector<KnnNeighbour>* out) const {
  if (k < 1) throw Error("KNN: k must be at least 1, not " + std::to_string(k));
  Distances(q, scratch);
  const std::size_t kk = std::min(static_cast<std::size_t>(k), size());
  auto nearer = [](const KnnNeighbour& a, const KnnNeighbour& b) {
    return a.distance2 < b.distance2 || (a.distance2 == b.distance2 && a.index < b.index);
  };
  // A max-heap of the kk nearest so far; most entries only meet the bound of its farthest.
  std::vector<KnnNeighbour>& heap = *out;
  heap.clear();
  const std::size_t n = size();
  for (std::size_t i = 0; i < kk; ++i) {
    heap.push_back({scratch[i], i});
    std::push_heap(heap.begin(), heap.end(), nearer);
  }
  float bound = heap.front().distance2;
  for (std::size_t i = kk; i < n; ++i) {
    if (scratch[i] > bound) continue;
    const KnnNeighbour c{scratch[i], i};
    if (!nearer(c, heap.front())) continue;
    std::pop_heap(heap.begin(), heap.end(), nearer);
    heap.back() = c;
    std::push_heap(heap.begin(), heap.end(), nearer);
    bound = heap.front().distance2;
  }
  std::sort_heap(heap.begin(), heap.end(), nearer);
}

KnnPoseModel::KnnPoseModel(std::shared_ptr<const KnnDatabase> db, const KnnOptions& options)
    : db_(std::move(db)), options_(options) {
  if (!db_) throw Error("KnnPoseModel: no database");
  if (options_.k < 1)
    throw Error("KnnPoseModel: k must be at least 1, not " + std::to_string(options_.k));
  if (!(options_.epsilon > 0)) throw Error("KnnPoseModel: epsilon must be positive");
  history_.resize(static_cast<std::size_t>(kHistory) * kFeatureDim);
  query_.resize(kKnnQueryDim);
  scratch_.resize(db_->size());
}

void KnnPoseModel::Push(const float* features, float* out132) {
  const long t = frames_++;
  std::copy(features, features + kFeatureDim, history_.data() + (t % kHistory) * kFeatureDim);
  std::array<const float*, kKnnLags.size()> frames;
  for (std::size_t i = 0; i < frames.size(); ++i)
    frames[i] = history_.data() + (std::max(t - kKnnLags[i], 0L) % kHistory) * kFeatureDim;
  const double heading = KnnQueryVector(frames, query_.data());
  db_->Nearest(query_.data(), options_.k, scratch_.data(), &neighbours_);
  std::fill(out132, out132 + kTargetDim, 0.f);
  double total = 0;
  for (const KnnNeighbour& n : neighbours_)
    total += 1 / (std::sqrt(n.distance2) + options_.epsilon);
  for (const KnnNeighbour& n : neighbours_) {
    const float w = static_cast<float>(1 / (std::sqrt(n.distance2) + options_.epsilon) / total);
    const float* d = db_->targets(n.index);
    for (int c = 0; c < kTargetDim; ++c) out132[c] += w * d[c];
  }
  TransformTargets(out132, 1, AxisRotation(1, heading));
}

}  // namespace ap
