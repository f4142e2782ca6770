// The KNN baseline: query vectors invariant to yaw and floor shifts, exact entries found with
// k = 1 (also among turned and shifted copies, giving the same pose up to the yaw), the
// packed-kernel distances against a naive loop, the nearest-first order, the #train split,
// and errors for bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "offline/knn_pose.h"
#include "runtime/features.h"

namespace ap {
namespace {

using test::Walk;

// A copy of a sequence with the whole motion turned about +Y and shifted along the floor.
SequenceArrays Moved(SequenceArrays s, double yaw, const Vec3& shift) {
  TransformFeatures(s.features.data(), s.frames, 3, AxisRotation(1, yaw), shift);
  TransformTargets(s.targets.data(), s.frames, AxisRotation(1, yaw));
  return s;
}

std::string Write(const std::string& name, const std::vector<SequenceArrays>& seqs,
                  int trackers = 3) {
  const std::string path = test::ScratchDir() / name;
  DatasetInfo info;
  info.num_trackers = trackers;
  WriteDataset(path, info, seqs);
  return path;
}

// The query vector of frame t of a feature array (history clamped at frame 0).
std::vector<float> QueryAt(const std::vector<float>& features, std::size_t t, double* heading) {
  std::array<const float*, kKnnLags.size()> frames;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::size_t lag = static_cast<std::size_t>(kKnnLags[i]);
    frames[i] = features.data() + (t > lag ? t - lag : 0) * 54;
  }
  std::vector<float> q(kKnnQueryDim);
  *heading = KnnQueryVector(frames, q.data());
  return q;
}

TEST(KnnQuery, IsInvariantToYawAndFloorShift) {
  const SequenceArrays a = MakeSequence(Walk(120), "a", 3);
  const SequenceArrays b = Moved(a, 2.0, Vec3(3, 0, -5));
  for (std::size_t t : {0, 5, 40, 119}) {
    double ha, hb;
    const auto qa = QueryAt(a.features, t, &ha), qb = QueryAt(b.features, t, &hb);
    for (int i = 0; i < kKnnQueryDim; ++i) ASSERT_NEAR(qa[i], qb[i], 2e-5) << t << " " << i;
    EXPECT_NEAR(std::remainder(hb - ha - 2.0, 2 * kPi), 0.0, 1e-5);
  }
  // The head height is absolute (it tells crouching from standing): a vertical shift shows.
  double ha, hc;
  const auto qc = QueryAt(Moved(a, 0, Vec3(0, 0.3, 0)).features, 40, &hc);
  EXPECT_NEAR(qc[0] - QueryAt(a.features, 40, &ha)[0], 0.3f, 1e-5f);
}

TEST(KnnDatabase, AnEntrysOwnQueryWithKOneGivesItsTargets) {
  const SequenceArrays a = MakeSequence(Walk(150), "a", 3),
                       b = MakeSequence(Walk(90, 60, 7), "b", 3);
  const auto data = Dataset::Load(Write("knn_exact.apds", {a, b}));
  const auto db = KnnDatabase::Build(*data, {0, 1}, 1);
  ASSERT_EQ(db->size(), 240u);
  // Streamed through the model, every frame finds itself (the model's history ring and the
  // database's stacked frames agree), and the pelvis comes back in the world heading.
  KnnOptions o;
  o.k = 1;
  KnnPoseModel model(db, o);
  float out[kTargetDim];
  for (std::size_t t = 0; t < b.frames; ++t) {
    model.Push(b.features.data() + t * 54, out);
    ASSERT_EQ(model.neighbours().size(), 1u);
    EXPECT_EQ(model.neighbours()[0].index, 150 + t);
    EXPECT_LT(model.neighbours()[0].distance2, 1e-4f);
    for (int c = 0; c < kTargetDim; ++c) ASSERT_NEAR(out[c], b.targets[t * kTargetDim + c], 2e-5);
  }
  // Reset starts a new stream: the history is clamped at its first frame again.
  model.Reset();
  model.Push(a.features.data(), out);
  EXPECT_EQ(model.neighbours()[0].index, 0u);
}

TEST(KnnDatabase, TurnedAndShiftedCopiesGiveTheSamePoseUpToTheYaw) {
  const SequenceArrays a = MakeSequence(Walk(100), "a", 3);
  const auto data = Dataset::Load(Write(
      "knn_copies.apds", {a, Moved(a, 1.0, Vec3(2, 0, 1)), Moved(a, -2.5, Vec3(-4, 0, 0.5))}));
  const auto db = KnnDatabase::Build(*data, {0, 1, 2}, 1);
  const double yaw = 0.6;
  const SequenceArrays q = Moved(a, yaw, Vec3(10, 0, -3));  // a copy the database does not hold
  for (int k : {1, 3}) {
    KnnOptions o;
    o.k = k;
    KnnPoseModel model(db, o);
    float out[kTargetDim];
    for (std::size_t t = 0; t < q.frames; ++t) {
      model.Push(q.features.data() + t * 54, out);
      // The k nearest are frame t of the copies, all at distance ~0.
      for (const KnnNeighbour& n : model.neighbours()) {
        EXPECT_EQ(n.index % 100, t);
        EXPECT_LT(n.distance2, 1e-4f);
      }
      // The query copy's own targets: the original pose with the pelvis turned by `yaw`.
      for (int c = 0; c < kTargetDim; ++c)
        ASSERT_NEAR(out[c], q.targets[t * kTargetDim + c], 1e-4) << k << " " << t << " " << c;
    }
  }
}

TEST(KnnDatabase, DistancesMatchANaiveLoopAndNearestIsSorted) {
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0, 1);
  const std::size_t n = 1000 + 7;  // not a multiple of the kernels' 16-column panels
  std::vector<float> queries(n * kKnnQueryDim), targets(n * kTargetDim, 0.f), q(kKnnQueryDim);
  for (float& v : queries) v = g(rng);
  for (float& v : q) v = g(rng);
  std::vector<double> want(n);
  for (std::size_t i = 0; i < n; ++i) {
    double s = 0;
    for (int c = 0; c < kKnnQueryDim; ++c) {
      const double e = double(q[c]) - queries[i * kKnnQueryDim + c];
      s += e * e;
    }
    want[i] = s;
  }
  std::vector<float> d(n);
  for (kernels::Isa isa : {kernels::Isa::kPortable, kernels::BestIsa()}) {
    kernels::SetDefaultIsa(isa);  // the database packs for the default kernels
    const KnnDatabase packed(queries, targets);
    packed.Distances(q.data(), d.data());
    for (std::size_t i = 0; i < n; ++i)
      ASSERT_NEAR(d[i], want[i], 1e-5 * want[i]) << kernels::IsaName(isa) << " " << i;
  }
  const KnnDatabase db(queries, targets);
  std::vector<KnnNeighbour> nn;
  db.Nearest(q.data(), 8, d.data(), &nn);
  ASSERT_EQ(nn.size(), 8u);
  std::vector<double> sorted = want;
  std::sort(sorted.begin(), sorted.end());
  for (std::size_t i = 0; i < nn.size(); ++i) {
    EXPECT_NEAR(want[nn[i].index], sorted[i], 1e-9) << i;
    if (i > 0) {
      EXPECT_LE(nn[i - 1].distance2, nn[i].distance2);
    }
  }
  // k larger than the database: all entries.
  const KnnDatabase small(std::vector<float>(queries.begin(), queries.begin() + 3 * kKnnQueryDim),
                          std::vector<float>(3 * kTargetDim, 0.f));
  small.Nearest(q.data(), 8, d.data(), &nn);
  EXPECT_EQ(nn.size(), 3u);
}

TEST(KnnDatabase, LoadTakesTheTrainersSplit) {
  std::vector<SequenceArrays> seqs;
  for (int i = 0; i < 40; ++i)
    seqs.push_back(MakeSequence(Walk(20 + i, 60, i), "s" + std::to_string(i), 3));
  const std::string path = Write("knn_split.apds", seqs);
  std::vector<std::size_t> train, val;
  std::vector<std::string> names;
  for (const SequenceArrays& s : seqs) names.push_back(s.name);
  SplitSequences(names, 0.05, 0, &train, &val);
  std::size_t frames = 0;
  for (std::size_t s : train) frames += (seqs[s].frames + 3) / 4;  // stride 4
  EXPECT_EQ(val.size(), 2u);
  EXPECT_EQ(KnnDatabase::Load(path + "#train", 4)->size(), frames);
  EXPECT_THROW(KnnDatabase::Load(path + "#test", 4), Error);
}

TEST(KnnDatabase, BadInputIsAnError) {
  EXPECT_THROW(KnnDatabase({}, {}), Error);  // empty
  EXPECT_THROW(KnnDatabase(std::vector<float>(100), std::vector<float>(kTargetDim)), Error);
  EXPECT_THROW(KnnDatabase(std::vector<float>(2 * kKnnQueryDim), std::vector<float>(kTargetDim)),
               Error);
  // A dataset with four trackers has 72 features per frame, not the 54 the KNN takes.
  const auto four = Dataset::Load(Write("knn_four.apds", {MakeSequence(Walk(30), "a", 4)}, 4));
  EXPECT_THROW(KnnDatabase::Build(*four, {0}, 1), Error);
  const SequenceArrays a = MakeSequence(Walk(30), "a", 3);
  const auto data = Dataset::Load(Write("knn_bad.apds", {a}));
  EXPECT_THROW(KnnDatabase::Build(*data, {0}, 0), Error);  // stride
  EXPECT_THROW(KnnDatabase::Build(*data, {1}, 1), Error);  // no such sequence
  EXPECT_THROW(KnnDatabase::Build(*data, {}, 1), Error);   // nothing selected: empty
  const auto db = KnnDatabase::Build(*data, {0}, 1);
  std::vector<float> scratch(db->size());
  std::vector<KnnNeighbour> nn;
  const std::vector<float> q(kKnnQueryDim, 0.f);
  EXPECT_THROW(db->Nearest(q.data(), 0, scratch.data(), &nn), Error);
  KnnOptions o;
  o.k = 0;
  EXPECT_THROW(KnnPoseModel(db, o), Error);
  EXPECT_THROW(KnnPoseModel(nullptr), Error);
}

}  // namespace
}  // namespace ap
