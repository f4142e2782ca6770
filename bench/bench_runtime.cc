// Per-frame cost of the runtime network on ONE core, at each precision (f32, bf16, int8):
// PoseNetwork::Forward on a 40-frame window, the paper model's per-frame Stream step, the
// streaming variant's Stream step (per-layer key/value cache, and exact-window), many users'
// streams in one StreamBatch call (user-frames/s at 1..256 users), and libtorch's forward of the
// same window in the same run (torch::set_num_threads(1), at::InferenceMode). Counters:
// frames/s, MFLOP per frame, GFLOP/s and the fraction of the core's measured peak at that
// precision (the runtime's own kernel on a large product), and Eigen's sgemm for scale. A
// summary of rates and ratios, all from this run, closes the output.
#include <benchmark/benchmark.h>

#include <time.h>
#include <Eigen/Core>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "bench_main.h"
#include "core/safetensors.h"
#include "runtime/kernels.h"
#include "runtime/network.h"
#include "runtime/smoothing.h"

#ifdef AP_HAVE_TORCH
#include "offline/train/model.h"
#include "offline/train/trainer.h"
#endif

namespace {

using ap::PoseNetwork;
using ap::StreamMode;
namespace kn = ap::kernels;
namespace bench = ap::bench;

// Random weights of the default network (54 -> 256, 3 layers, 8 heads, ff 2048), written with
// the core safetensors writer in the trainer's format.
std::string WeightsFile(const std::string& variant) {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("ap_bench_runtime_" + variant + ".safetensors"))
          .string();
  std::mt19937 rng(1);
  std::normal_distribution<float> g(0.f, 0.05f);
  ap::SafeTensorsWriter w;
  auto add = [&](const std::string& n, std::vector<std::int64_t> shape) {
    std::int64_t numel = 1;
    for (auto d : shape) numel *= d;
    std::vector<float> v(static_cast<std::size_t>(numel));
    for (float& x : v) x = g(rng);
    if (n.find("norm") != std::string::npos && n.find("weight") != std::string::npos)
      for (float& x : v) x += 1.f;
    w.Add(n, shape, v.data());
  };
  const std::int64_t D = 256, F = 54, FF = 2048, Hs = 256, Hd = 256;
  auto lin = [&](const std::string& p, std::int64_t o, std::int64_t i) {
    add(p + ".weight", {o, i});
    add(p + ".bias", {o});
  };
  lin("linear_embedding", D, F);
  for (int l = 0; l < 3; ++l) {
    const std::string p = "transformer_encoder.layers." + std::to_string(l) + ".";
    add(p + "self_attn.in_proj_weight", {3 * D, D});
    add(p + "self_attn.in_proj_bias", {3 * D});
    lin(p + "self_attn.out_proj", D, D);
    lin(p + "linear1", FF, D);
    lin(p + "linear2", D, FF);
    for (const char* n : {"norm1", "norm2"}) {
      add(p + n + ".weight", {D});
      add(p + n + ".bias", {D});
    }
  }
  lin("stabilizer.0", Hs, D);
  lin("stabilizer.2", 6, Hs);
  lin("joint_rotation_decoder.0", Hd, D);
  lin("joint_rotation_decoder.2", 126, Hd);
  w.SetMetadata("config", "{\"model\": {\"variant\": \"" + variant +
                              "\", \"input_dim\": 54, \"d_model\": 256, \"layers\": 3, \"heads\": "
                              "8, \"ff\": 2048, \"stabilizer_hidden\": 256, \"decoder_hidden\": "
                              "256, \"window\": 40}}");
  w.Write(path);
  return path;
}

PoseNetwork& Net(const std::string& variant, kn::Isa isa,
                 kn::Precision precision = kn::Precision::kF32) {
  static std::map<std::tuple<std::string, int, int>, std::unique_ptr<PoseNetwork>> nets;
  auto key = std::make_tuple(variant, static_cast<int>(isa), static_cast<int>(precision));
  auto& p = nets[key];
  if (!p) {
    const kn::Isa old = kn::DefaultIsa();
    kn::SetDefaultIsa(isa);
    ap::LoadOptions o;
    o.precision = precision;
    p = std::make_unique<PoseNetwork>(PoseNetwork::Load(WeightsFile(variant), o));
    kn::SetDefaultIsa(old);
  }
  return *p;
}

// Thread CPU time, as Google Benchmark's rates (the machine may be shared).
double CpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Rates of this run for the closing summary, by key: every timed run of a benchmark with its
// iteration count. Google Benchmark's estimation runs come first with fewer iterations; the
// measured runs (one per repetition) all have the final count.
struct RateRuns {
  long long iterations = 0;   // the largest count so far: the measured runs'
  std::vector<double> rates;  // the rates of the runs with that count
};
std::map<std::string, RateRuns>& Rates() {
  static std::map<std::string, RateRuns> r;
  return r;
}
void AddRate(const std::string& key, long long iterations, double rate) {
  RateRuns& r = Rates()[key];
  if (iterations < r.iterations) return;
  if (iterations > r.iterations) r = RateRuns{iterations, {}};
  r.rates.push_back(rate);
}

// Times the benchmark loop in thread CPU time and records `per_iteration` units per iteration.
template <typename Body>
void TimedLoop(benchmark::State& state, const std::string& key, double per_iteration, Body body) {
  const double t0 = CpuSeconds();
  for (auto _ : state) body();
  const double el = CpuSeconds() - t0;
  if (el > 0)
    AddRate(key, static_cast<long long>(state.iterations()),
            per_iteration * static_cast<double>(state.iterations()) / el);
}

const kn::Precision kPrecisions[] = {kn::Precision::kF32, kn::Precision::kBF16,
                                     kn::Precision::kInt8};

// Skips a benchmark whose kernels this CPU lacks; true when it may run.
bool Runnable(benchmark::State& state, kn::Isa isa, kn::Precision p) {
  if (isa == kn::Isa::kAvx512 && kn::BestIsa() != kn::Isa::kAvx512) {
    state.SkipWithError("no AVX-512");
    return false;
  }
  if (!kn::HasFastPrecision(p)) {
    state.SkipWithError("no AVX512-BF16 / VNNI for this precision");
    return false;
  }
  return true;
}

std::vector<float> Frames(int n) {
  std::mt19937 rng(2);
  std::normal_distribution<float> g(0.f, 0.5f);
  std::vector<float> v(static_cast<std::size_t>(n) * 54);
  for (float& x : v) x = g(rng);
  return v;
}

// GFLOP/s of the runtime's Linear kernel on [rows x k] x [k x n] for about `seconds`.
double KernelGflops(kn::Isa isa, kn::Precision precision, int rows, int k, int n, double seconds) {
  std::vector<float> a(static_cast<std::size_t>(rows) * k, 0.5f),
      w(static_cast<std::size_t>(n) * k, 0.25f), b(static_cast<std::size_t>(n), 0.f),
      c(static_cast<std::size_t>(rows) * n);
  kn::PackedLinear p;
  p.Pack(w.data(), b.data(), n, k, isa, precision);
  const double t0 = CpuSeconds();
  long long it = 0;
  double el = 0;
  do {
    kn::Linear(a.data(), k, rows, p, c.data(), n, nullptr, 0, false);
    ++it;
    el = CpuSeconds() - t0;
  } while (el < seconds);
  return 2.0 * rows * k * n * static_cast<double>(it) / el / 1e9;
}

// The core's peak at a precision: the best rate of the runtime's kernel at that precision on a
// large, cache-friendly product (for bf16 / int8, the products of 2 / 4 multiply-adds per lane
// per instruction count as 2 / 4 FLOP pairs, so a peak above float32's is the faster kernel).
double PeakGflops(kn::Precision precision = kn::Precision::kF32) {
  static std::map<int, double> peaks;
  auto it = peaks.find(static_cast<int>(precision));
  if (it != peaks.end()) return it->second;
  const double g = KernelGflops(kn::BestIsa(), precision, 240, 512, 1024, 0.5);
  std::printf("single-core peak (runtime %s %s product 240x512x1024): %.1f GFLOP/s\n",
              kn::IsaName(kn::BestIsa()), kn::PrecisionName(precision), g);
  AddRate(std::string("peak/") + kn::PrecisionName(precision), 1, g);
  return peaks[static_cast<int>(precision)] = g;
}

void Counters(benchmark::State& state, double flops_per_frame,
              kn::Precision precision = kn::Precision::kF32) {
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["MFLOP/frame"] = flops_per_frame / 1e6;
  state.counters["GFLOP/s"] = benchmark::Counter(
      flops_per_frame * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
  state.counters["peak_GFLOP/s"] = PeakGflops(precision);
  state.counters["peak_frac"] = benchmark::Counter(
      flops_per_frame * static_cast<double>(state.iterations()) / 1e9 / PeakGflops(precision),
      benchmark::Counter::kIsRate);
}

void BM_Gemm(benchmark::State& state) {
  const kn::Isa isa = static_cast<kn::Isa>(state.range(0));
  const kn::Precision prec = kPrecisions[state.range(4)];
  if (!Runnable(state, isa, prec)) return;
  const int m = static_cast<int>(state.range(1)), k = static_cast<int>(state.range(2)),
            n = static_cast<int>(state.range(3));
  std::vector<float> a(static_cast<std::size_t>(m) * k, 0.5f),
      w(static_cast<std::size_t>(n) * k, 0.25f), b(static_cast<std::size_t>(n), 0.f),
      c(static_cast<std::size_t>(m) * n);
  kn::PackedLinear p;
  p.Pack(w.data(), b.data(), n, k, isa, prec);
  for (auto _ : state) {
    kn::Linear(a.data(), k, m, p, c.data(), n, nullptr, 0, false);
    benchmark::DoNotOptimize(c.data());
  }
  state.SetLabel(std::string(kn::IsaName(isa)) + "/" + kn::PrecisionName(prec));
  state.counters["GFLOP/s"] = benchmark::Counter(
      2.0 * m * k * n * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
}
// Runtime kernel (0 = portable/Eigen, 1 = AVX-512) on the peak shape and the network's shapes
// (feed-forward in/out on a window of 40 frames and one frame), at each precision (last arg).
BENCHMARK(BM_Gemm)
    ->ArgsProduct({{0, 1}, {240}, {512}, {1024}, {0}})
    ->ArgsProduct({{1}, {240}, {512}, {1024}, {1, 2}})
    ->ArgsProduct({{1}, {40}, {256}, {2048}, {0, 1, 2}})
    ->ArgsProduct({{1}, {40}, {2048}, {256}, {0, 1, 2}})
    ->ArgsProduct({{1}, {1}, {256}, {2048}, {0, 1, 2}})
    ->ArgsProduct({{1}, {1}, {2048}, {256}, {0, 1, 2}});

void BM_EigenSgemm(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  using M = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  M a = M::Random(n, n), b = M::Random(n, n), c(n, n);
  for (auto _ : state) {
    c.noalias() = a * b.transpose();
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["GFLOP/s"] = benchmark::Counter(
      2.0 * n * n * n * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EigenSgemm)->Arg(512);

// (a) Forward on a full 40-frame window (one output per call = per frame).
void BM_Forward40(benchmark::State& state) {
  const kn::Isa isa = static_cast<kn::Isa>(state.range(0));
  const kn::Precision prec = kPrecisions[state.range(2)];
  if (!Runnable(state, isa, prec)) return;
  const std::string variant = state.range(1) ? "streaming" : "paper";
  PoseNetwork& net = Net(variant, isa, prec);
  const std::vector<float> x = Frames(40);
  float out[132];
  TimedLoop(state, "forward40/" + variant + "/" + kn::IsaName(isa) + "/" + kn::PrecisionName(prec),
            1.0, [&] {
              net.Forward(x.data(), 40, out);
              benchmark::DoNotOptimize(out);
            });
  state.SetLabel(variant + "/" + kn::IsaName(isa) + "/" + kn::PrecisionName(prec));
  Counters(state, net.ForwardFlops(40), prec);
}
BENCHMARK(BM_Forward40)
    ->ArgsProduct({{0, 1}, {0, 1}, {0}})
    ->ArgsProduct({{1}, {0, 1}, {1, 2}})
    ->Unit(benchmark::kMicrosecond);

// (b), (c) One Stream step with a full window (after 40 warm-up frames).
void BM_StreamStep(benchmark::State& state) {
  const kn::Isa isa = static_cast<kn::Isa>(state.range(0));
  const kn::Precision prec = kPrecisions[state.range(3)];
  if (!Runnable(state, isa, prec)) return;
  const std::string variant = state.range(1) ? "streaming" : "paper";
  const StreamMode mode = state.range(2) ? StreamMode::kLayerCache : StreamMode::kExactWindow;
  PoseNetwork& net = Net(variant, isa, prec);
  PoseNetwork::Stream s = net.NewStream(mode);
  const std::vector<float> x = Frames(64);
  float out[132];
  for (int t = 0; t < 40; ++t) s.Push(x.data() + t * 54, out);
  int t = 0;
  const std::string label = variant + "/" + (state.range(2) ? "layer-cache" : "exact-window") +
                            "/" + kn::IsaName(isa) + "/" + kn::PrecisionName(prec);
  TimedLoop(state, "step/" + label, 1.0, [&] {
    s.Push(x.data() + (t++ % 64) * 54, out);
    benchmark::DoNotOptimize(out);
  });
  state.SetLabel(label);
  Counters(state, net.StreamStepFlops(mode), prec);
}
BENCHMARK(BM_StreamStep)
    ->Args({0, 0, 0, 0})
    ->Args({1, 0, 0, 0})
    ->Args({1, 0, 0, 1})
    ->Args({1, 0, 0, 2})
    ->Args({0, 1, 1, 0})
    ->Args({1, 1, 1, 0})
    ->Args({1, 1, 1, 1})
    ->Args({1, 1, 1, 2})
    ->Args({1, 1, 0, 0})
    ->Unit(benchmark::kMicrosecond);

// (e) Many users: one StreamBatch step of N streaming-variant streams (full windows), the
// user-frames/s of a server animating N users with one matrix product per layer.
void BM_StreamBatch(benchmark::State& state) {
  const kn::Precision prec = kPrecisions[state.range(1)];
  if (!Runnable(state, kn::BestIsa(), prec)) return;
  const int users = static_cast<int>(state.range(0));
  PoseNetwork& net = Net("streaming", kn::BestIsa(), prec);
  std::vector<PoseNetwork::Stream> streams;
  for (int u = 0; u < users; ++u) streams.push_back(net.NewStream());
  PoseNetwork::StreamBatch batch(net, users);
  std::vector<PoseNetwork::Stream*> sp;
  for (auto& s : streams) sp.push_back(&s);
  const std::vector<float> x = Frames(users + 64);
  std::vector<float> out(static_cast<std::size_t>(users) * 132);
  std::vector<const float*> in(static_cast<std::size_t>(users));
  std::vector<float*> op(static_cast<std::size_t>(users));
  int t = 0;
  auto step = [&] {
    for (int u = 0; u < users; ++u) {
      in[u] = x.data() + ((u + t) % (users + 64)) * 54;
      op[u] = out.data() + u * 132;
    }
    ++t;
    batch.Push(sp.data(), in.data(), op.data(), users);
  };
  for (int w = 0; w < 40; ++w) step();
  TimedLoop(state, "batch/" + std::to_string(users) + "/" + kn::PrecisionName(prec), users, [&] {
    step();
    benchmark::DoNotOptimize(out.data());
  });
  state.SetLabel(std::to_string(users) + " users/" + kn::PrecisionName(prec));
  state.counters["user-frames/s"] =
      benchmark::Counter(static_cast<double>(users) * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate);
  const double flops = static_cast<double>(users) * net.StreamStepFlops(StreamMode::kLayerCache);
  state.counters["GFLOP/s"] = benchmark::Counter(
      flops * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
  state.counters["peak_frac"] =
      benchmark::Counter(flops * static_cast<double>(state.iterations()) / 1e9 / PeakGflops(prec),
                         benchmark::Counter::kIsRate);
}
BENCHMARK(BM_StreamBatch)
    ->ArgsProduct({{1, 4, 16, 64, 256}, {0, 1, 2}})
    ->Unit(benchmark::kMicrosecond);

#ifdef AP_HAVE_TORCH
// (d) libtorch: the trainer's model forward (last-frame output) on one 40-frame window.
void BM_TorchForward40(benchmark::State& state) {
  torch::set_num_threads(1);
  ap::ModelConfig m;
  m.variant = state.range(0) ? ap::Variant::kStreaming : ap::Variant::kPaper;
  const std::string variant = ap::VariantName(m.variant);
  const bool fast = state.range(1) != 0;
  if (fast && !ap::FastGemmAvailable()) return state.SkipWithError("dnnl_sgemm not found");
  ap::SetFastGemm(fast);
  torch::manual_seed(1);
  ap::AvatarPoserNet net(m);
  net->eval();
  at::InferenceMode guard;
  const std::vector<float> xv = Frames(40);
  torch::Tensor x = torch::from_blob(const_cast<float*>(xv.data()), {1, 40, 54}, torch::kFloat);
  TimedLoop(state, "torch/" + variant + (fast ? "/onednn" : "/ops"), 1.0, [&] {
    torch::Tensor y = net->ForwardLast(x);
    benchmark::DoNotOptimize(y.data_ptr<float>());
  });
  ap::SetFastGemm(true);
  state.SetLabel(variant + (fast ? "/torch+onednn-sgemm" : "/torch-ops"));
  Counters(state, Net(variant, kn::BestIsa()).ForwardFlops(40));
}
BENCHMARK(BM_TorchForward40)->ArgsProduct({{0, 1}, {0, 1}})->Unit(benchmark::kMicrosecond);
#endif

}  // namespace

// The output filter on one frame's 132 outputs (docs/runtime.md, "Output filter").
void BM_OutputSmoother(benchmark::State& state) {
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0.f, 0.1f);
  std::vector<std::vector<float>> frames(64, std::vector<float>(132));
  for (auto& f : frames)
    for (float& x : f) x = n(rng);
  ap::OutputSmoother s(ap::SmoothingParams::All({20, 1, 1}), 132);
  std::vector<float> out(132);
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& f = frames[i++ % frames.size()];
    std::copy(f.begin(), f.end(), out.begin());
    s.Filter(out.data(), 1 / 60.0);
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_OutputSmoother);

namespace {

// The closing summary: the figures, each a rate or ratio of this run, as the median of
// its measured runs and, where there were several (--benchmark_repetitions), their range.
void PrintSummary() {
  const auto& r = Rates();
  auto get = [&](const std::string& k) {
    auto it = r.find(k);
    return it == r.end() ? bench::Spread{} : bench::SpreadOf(it->second.rates);
  };
  // " 1234 [1200..1250]"; a ratio's range is that of its numerator's runs over the median of
  // its denominator's.
  auto show = [](const bench::Spread& s, const char* format, double scale = 1) {
    std::printf(format, s.median / scale);
    if (s.runs > 1) {
      std::printf(" [");
      std::printf(format, s.min / scale);
      std::printf("..");
      std::printf(format, s.max / scale);
      std::printf("]");
    }
  };
  const std::string isa = kn::IsaName(kn::BestIsa());
  std::size_t runs = 0;
  for (const auto& [key, v] : r) runs = std::max(runs, v.rates.size());
  std::printf(
      "\nsummary (one core; frames/s in thread CPU time; the median of %zu runs [min..max])\n",
      runs);
  for (const char* v : {"paper", "streaming"}) {
    std::printf("  %-9s  40-frame forward:", v);
    bench::Spread best;
    for (kn::Precision p : kPrecisions) {
      const bench::Spread f =
          get(std::string("forward40/") + v + "/" + isa + "/" + kn::PrecisionName(p));
      if (f.median > best.median) best = f;
      if (f.runs == 0) continue;
      std::printf("  %s ", kn::PrecisionName(p));
      show(f, "%.0f");
    }
    bench::Spread torch = get(std::string("torch/") + v + "/onednn");
    const bench::Spread ops = get(std::string("torch/") + v + "/ops");
    if (ops.median > torch.median) torch = ops;
    if (torch.runs > 0) {
      std::printf("  | libtorch ");
      show(torch, "%.0f");
      std::printf(" | fastest / libtorch ");
      show(best, "%.1fx", torch.median);
    }
    std::printf("\n");
  }
  std::printf("  streaming step (layer cache), 1 user:");
  for (kn::Precision p : kPrecisions) {
    const bench::Spread f =
        get(std::string("step/streaming/layer-cache/") + isa + "/" + kn::PrecisionName(p));
    if (f.runs == 0) continue;
    std::printf("  %s ", kn::PrecisionName(p));
    show(f, "%.0f");
  }
  bench::Spread torch_s = get("torch/streaming/onednn");
  const bench::Spread ops_s = get("torch/streaming/ops");
  if (ops_s.median > torch_s.median) torch_s = ops_s;
  if (torch_s.runs > 0) {
    std::printf("  | vs libtorch's forward:");
    for (kn::Precision p : kPrecisions) {
      const bench::Spread f =
          get(std::string("step/streaming/layer-cache/") + isa + "/" + kn::PrecisionName(p));
      if (f.runs == 0) continue;
      std::printf("  %s ", kn::PrecisionName(p));
      show(f, "%.1fx", torch_s.median);
    }
  }
  std::printf("\n  user-frames/s (StreamBatch):\n");
  for (kn::Precision p : kPrecisions) {
    std::printf("    %-5s", kn::PrecisionName(p));
    for (int n : {1, 4, 16, 64, 256}) {
      const bench::Spread f = get("batch/" + std::to_string(n) + "/" + kn::PrecisionName(p));
      if (f.runs == 0) continue;
      std::printf("  N=%d ", n);
      show(f, "%.0f");
    }
    std::printf("\n");
  }
  std::printf("  peak GFLOP/s:");
  for (kn::Precision p : kPrecisions) {
    const bench::Spread g = get(std::string("peak/") + kn::PrecisionName(p));
    if (g.runs == 0) continue;
    std::printf("  %s ", kn::PrecisionName(p));
    show(g, "%.1f");
  }
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  const int status = ap::bench::Main(argc, argv);
  if (status == 0) PrintSummary();
  return status;
}
