// The KNN baseline's query time (offline/knn_pose.h): one query against the P1 training
// database (every stride-th frame of p1-train.apds#train, 135-value query vectors, k = 8), by
// brute force with the runtime's packed kernels (AVX-512 and portable), and, when they are
// installed, with the system BLAS (cblas_sgemv; Debian's default is the reference BLAS) and a
// nanoflann kd-tree (libnanoflann-dev). The queries are real: frames of p1-test.apds.
// Run from the repository root: build/bin/bench_knn (docs/baselines.md has the numbers).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <map>
#include <memory>
#include <numeric>

#include "bench_main.h"
#include "offline/knn_pose.h"
#include "runtime/kernels.h"

#if defined(AP_HAVE_CBLAS) && __has_include(<cblas.h>)
#include <cblas.h>
#define AP_BENCH_CBLAS 1
#endif
#if __has_include(<nanoflann.hpp>)
#include <nanoflann.hpp>
#define AP_BENCH_NANOFLANN 1
#endif

namespace ap {
namespace {

constexpr int kK = 8;

struct Entries {
  std::vector<float> queries, targets;
  std::size_t size() const { return targets.size() / kTargetDim; }
};

// The training entries at a stride (cached), and 256 test queries.
const Entries* TrainEntries(int stride) {
  static std::map<int, Entries> cache;
  static DatasetPart part;
  auto it = cache.find(stride);
  if (it != cache.end()) return &it->second;
  if (!part.data) part = LoadDatasetPart("data/prepared/p1-train.apds#train", 0.05, 0);
  Entries& e = cache[stride];
  KnnDatabase::Entries(*part.data, part.sequences, stride, &e.queries, &e.targets);
  return &e;
}

const std::vector<float>& TestQueries() {
  static std::vector<float> q;
  if (q.empty()) {
    const auto test = Dataset::Load("data/prepared/p1-test.apds");
    std::vector<std::size_t> seqs;
    for (std::size_t s = 0; s < test->size(); s += test->size() / 16 + 1) seqs.push_back(s);
    std::vector<float> targets;
    KnnDatabase::Entries(*test, seqs, 97, &q, &targets);
    q.resize(std::min<std::size_t>(q.size(), 256 * kKnnQueryDim));
  }
  return q;
}

void Counters(benchmark::State& state, std::size_t n) {
  state.counters["entries"] = static_cast<double>(n);
  state.counters["MB"] = static_cast<double>(n * kKnnQueryDim * sizeof(float)) / 1e6;
}

// Whole queries (distances, then the k nearest) with the packed kernels of `isa`.
void Packed(benchmark::State& state, kernels::Isa isa, bool nearest) {
  const Entries* e;
  try {
    e = TrainEntries(static_cast<int>(state.range(0)));
  } catch (const std::exception& ex) {
    state.SkipWithError(ex.what());
    return;
  }
  kernels::SetDefaultIsa(isa);
  const KnnDatabase db(e->queries, e->targets);
  kernels::SetDefaultIsa(kernels::BestIsa());
  const std::vector<float>& q = TestQueries();
  const std::size_t nq = q.size() / kKnnQueryDim;
  std::vector<float> scratch(db.size());
  std::vector<KnnNeighbour> nn;
  std::size_t i = 0;
  for (auto _ : state) {
    const float* qi = q.data() + (i++ % nq) * kKnnQueryDim;
    if (nearest) {
      db.Nearest(qi, kK, scratch.data(), &nn);
      benchmark::DoNotOptimize(nn.data());
    } else {
      db.Distances(qi, scratch.data());
      benchmark::DoNotOptimize(scratch.data());
    }
  }
  Counters(state, db.size());
}

void BM_KnnQuery_Packed(benchmark::State& state) { Packed(state, kernels::BestIsa(), true); }
void BM_KnnQuery_Portable(benchmark::State& state) { Packed(state, kernels::Isa::kPortable, true); }
void BM_KnnDistances_Packed(benchmark::State& state) { Packed(state, kernels::BestIsa(), false); }
// The database strides every full query runs at (the argument of TrainEntries).
void AllStrides(benchmark::internal::Benchmark* b) {
  for (int stride : {1, 4, 8, 16, 32}) b->Arg(stride);
}
BENCHMARK(BM_KnnQuery_Packed)->Apply(AllStrides)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_KnnQuery_Portable)->Arg(8)->Arg(16)->Arg(32)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_KnnDistances_Packed)->Arg(8)->Arg(16)->Unit(benchmark::kMicrosecond);

#ifdef AP_BENCH_CBLAS
// The same distances with the system BLAS: sgemv of the row-major entries, plus the norms.
void BM_KnnDistances_Cblas(benchmark::State& state) {
  const Entries* e = TrainEntries(static_cast<int>(state.range(0)));
  const int n = static_cast<int>(e->size());
  std::vector<float> norms(n), out(n);
  for (int j = 0; j < n; ++j) {
    const float* d = e->queries.data() + static_cast<std::size_t>(j) * kKnnQueryDim;
    norms[j] = std::inner_product(d, d + kKnnQueryDim, d, 0.f);
  }
  const std::vector<float>& q = TestQueries();
  const std::size_t nq = q.size() / kKnnQueryDim;
  std::size_t i = 0;
  for (auto _ : state) {
    const float* qi = q.data() + (i++ % nq) * kKnnQueryDim;
    const float q2 = std::inner_product(qi, qi + kKnnQueryDim, qi, 0.f);
    cblas_sgemv(CblasRowMajor, CblasNoTrans, n, kKnnQueryDim, -2.f, e->queries.data(), kKnnQueryDim,
                qi, 1, 0.f, out.data(), 1);
    for (int j = 0; j < n; ++j) out[j] = std::max(0.f, out[j] + q2 + norms[j]);
    benchmark::DoNotOptimize(out.data());
  }
  Counters(state, e->size());
}
BENCHMARK(BM_KnnDistances_Cblas)->Arg(8)->Arg(16)->Unit(benchmark::kMicrosecond);
#endif

#ifdef AP_BENCH_NANOFLANN
// An exact kd-tree search (nanoflann, leaves of 16 entries) for the k nearest.
struct Cloud {
  const Entries* e;
  std::size_t kdtree_get_point_count() const { return e->size(); }
  float kdtree_get_pt(std::size_t i, std::size_t d) const {
    return e->queries[i * kKnnQueryDim + d];
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>, Cloud,
                                                 kKnnQueryDim, std::uint32_t>;

void BM_KnnQuery_Nanoflann(benchmark::State& state) {
  const Cloud cloud{TrainEntries(static_cast<int>(state.range(0)))};
  Tree tree(kKnnQueryDim, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  const std::vector<float>& q = TestQueries();
  const std::size_t nq = q.size() / kKnnQueryDim;
  std::uint32_t idx[kK];
  float dist[kK];
  std::size_t i = 0;
  for (auto _ : state) {
    nanoflann::KNNResultSet<float, std::uint32_t> result(kK);
    result.init(idx, dist);
    tree.findNeighbors(result, q.data() + (i++ % nq) * kKnnQueryDim, nanoflann::SearchParams());
    benchmark::DoNotOptimize(idx);
  }
  Counters(state, cloud.e->size());
}
BENCHMARK(BM_KnnQuery_Nanoflann)->Apply(AllStrides)->Unit(benchmark::kMicrosecond);
#endif

}  // namespace
}  // namespace ap

int main(int argc, char** argv) { return ap::bench::Main(argc, argv); }
