// Per-frame cost of the runtime network on ONE core: PoseNetwork::Forward on a 40-frame window,
// the paper model's per-frame Stream step, the streaming variant's Stream step (per-layer
// key/value cache, and exact-window), and libtorch's forward of the same window in the same run
// (torch::set_num_threads(1), at::InferenceMode; only when built with the trainer). Counters:
// frames/s, MFLOP per frame, GFLOP/s and the fraction of the core's measured peak, the sgemm
// rate of the runtime's own kernel (and Eigen's, with the default flags) in this binary.
#include <benchmark/benchmark.h>

#include <time.h>
#include <Eigen/Core>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <random>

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

PoseNetwork& Net(const std::string& variant, kn::Isa isa) {
  static std::map<std::pair<std::string, int>, std::unique_ptr<PoseNetwork>> nets;
  auto key = std::make_pair(variant, static_cast<int>(isa));
  auto& p = nets[key];
  if (!p) {
    const kn::Isa old = kn::DefaultIsa();
    kn::SetDefaultIsa(isa);
    p = std::make_unique<PoseNetwork>(PoseNetwork::Load(WeightsFile(variant)));
    kn::SetDefaultIsa(old);
  }
  return *p;
}

std::vector<float> Frames(int n) {
  std::mt19937 rng(2);
  std::normal_distribution<float> g(0.f, 0.5f);
  std::vector<float> v(static_cast<std::size_t>(n) * 54);
  for (float& x : v) x = g(rng);
  return v;
}

// GFLOP/s of the runtime's Linear kernel on [rows x k] x [k x n] for about `seconds`.
double KernelGflops(kn::Isa isa, int rows, int k, int n, double seconds) {
  std::vector<float> a(static_cast<std::size_t>(rows) * k, 0.5f),
      w(static_cast<std::size_t>(n) * k, 0.25f), b(static_cast<std::size_t>(n), 0.f),
      c(static_cast<std::size_t>(rows) * n);
  kn::PackedLinear p;
  p.Pack(w.data(), b.data(), n, k, isa);
  // Thread CPU time, as Google Benchmark's rates (the machine may be shared).
  auto cpu = [] {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  };
  const double t0 = cpu();
  long long it = 0;
  double el = 0;
  do {
    kn::Linear(a.data(), k, rows, p, c.data(), n, nullptr, 0, false);
    ++it;
    el = cpu() - t0;
  } while (el < seconds);
  return 2.0 * rows * k * n * static_cast<double>(it) / el / 1e9;
}

// The core's peak: the best sgemm rate of the runtime kernel (a large, cache-friendly product).
double PeakGflops() {
  static const double peak = [] {
    const double g = KernelGflops(kn::BestIsa(), 240, 512, 1024, 0.5);
    std::printf("single-core peak (runtime %s sgemm 240x512x1024): %.1f GFLOP/s\n",
                kn::IsaName(kn::BestIsa()), g);
    return g;
  }();
  return peak;
}

void Counters(benchmark::State& state, double flops_per_frame) {
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["MFLOP/frame"] = flops_per_frame / 1e6;
  state.counters["GFLOP/s"] = benchmark::Counter(
      flops_per_frame * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
  state.counters["peak_GFLOP/s"] = PeakGflops();
  state.counters["peak_frac"] = benchmark::Counter(
      flops_per_frame * static_cast<double>(state.iterations()) / 1e9 / PeakGflops(),
      benchmark::Counter::kIsRate);
}

void BM_Sgemm(benchmark::State& state) {
  const kn::Isa isa = static_cast<kn::Isa>(state.range(0));
  if (isa == kn::Isa::kAvx512 && kn::BestIsa() != kn::Isa::kAvx512)
    return state.SkipWithError("no AVX-512");
  const int m = static_cast<int>(state.range(1)), k = static_cast<int>(state.range(2)),
            n = static_cast<int>(state.range(3));
  std::vector<float> a(static_cast<std::size_t>(m) * k, 0.5f),
      w(static_cast<std::size_t>(n) * k, 0.25f), b(static_cast<std::size_t>(n), 0.f),
      c(static_cast<std::size_t>(m) * n);
  kn::PackedLinear p;
  p.Pack(w.data(), b.data(), n, k, isa);
  for (auto _ : state) {
    kn::Linear(a.data(), k, m, p, c.data(), n, nullptr, 0, false);
    benchmark::DoNotOptimize(c.data());
  }
  state.SetLabel(kn::IsaName(isa));
  state.counters["GFLOP/s"] = benchmark::Counter(
      2.0 * m * k * n * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
}
// Runtime kernel (0 = portable/Eigen, 1 = AVX-512) on the peak shape and the network's shapes:
// feed-forward in/out on a window of 40 frames and one frame.
BENCHMARK(BM_Sgemm)
    ->ArgsProduct({{0, 1}, {240}, {512}, {1024}})
    ->ArgsProduct({{0, 1}, {40}, {256}, {2048}})
    ->ArgsProduct({{0, 1}, {40}, {2048}, {256}})
    ->ArgsProduct({{0, 1}, {1}, {256}, {2048}})
    ->ArgsProduct({{0, 1}, {1}, {2048}, {256}});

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
  if (isa == kn::Isa::kAvx512 && kn::BestIsa() != kn::Isa::kAvx512)
    return state.SkipWithError("no AVX-512");
  const std::string variant = state.range(1) ? "streaming" : "paper";
  PoseNetwork& net = Net(variant, isa);
  const std::vector<float> x = Frames(40);
  float out[132];
  for (auto _ : state) {
    net.Forward(x.data(), 40, out);
    benchmark::DoNotOptimize(out);
  }
  state.SetLabel(variant + "/" + kn::IsaName(isa));
  Counters(state, net.ForwardFlops(40));
}
BENCHMARK(BM_Forward40)->ArgsProduct({{0, 1}, {0, 1}})->Unit(benchmark::kMicrosecond);

// (b), (c) One Stream step with a full window (after 40 warm-up frames).
void BM_StreamStep(benchmark::State& state) {
  const kn::Isa isa = static_cast<kn::Isa>(state.range(0));
  if (isa == kn::Isa::kAvx512 && kn::BestIsa() != kn::Isa::kAvx512)
    return state.SkipWithError("no AVX-512");
  const std::string variant = state.range(1) ? "streaming" : "paper";
  const StreamMode mode = state.range(2) ? StreamMode::kLayerCache : StreamMode::kExactWindow;
  PoseNetwork& net = Net(variant, isa);
  PoseNetwork::Stream s = net.NewStream(mode);
  const std::vector<float> x = Frames(64);
  float out[132];
  for (int t = 0; t < 40; ++t) s.Push(x.data() + t * 54, out);
  int t = 0;
  for (auto _ : state) {
    s.Push(x.data() + (t++ % 64) * 54, out);
    benchmark::DoNotOptimize(out);
  }
  state.SetLabel(variant + "/" + (state.range(2) ? "layer-cache" : "exact-window") + "/" +
                 kn::IsaName(isa));
  Counters(state, net.StreamStepFlops(mode));
}
BENCHMARK(BM_StreamStep)
    ->Args({0, 0, 0})
    ->Args({1, 0, 0})
    ->Args({0, 1, 1})
    ->Args({1, 1, 1})
    ->Args({1, 1, 0})
    ->Unit(benchmark::kMicrosecond);

#ifdef AP_HAVE_TORCH
// (d) libtorch: the trainer's model forward (last-frame output) on one 40-frame window.
void BM_TorchForward40(benchmark::State& state) {
  torch::set_num_threads(1);
  const std::string variant = state.range(0) ? "streaming" : "paper";
  const bool fast = state.range(1) != 0;
  if (fast && !ap::FastGemmAvailable()) return state.SkipWithError("dnnl_sgemm not found");
  ap::SetFastGemm(fast);
  ap::ModelConfig m;
  m.variant = variant;
  torch::manual_seed(1);
  ap::AvatarPoserNet net(m);
  net->eval();
  at::InferenceMode guard;
  const std::vector<float> xv = Frames(40);
  torch::Tensor x = torch::from_blob(const_cast<float*>(xv.data()), {1, 40, 54}, torch::kFloat);
  for (auto _ : state) {
    torch::Tensor y = net->ForwardLast(x);
    benchmark::DoNotOptimize(y.data_ptr<float>());
  }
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

BENCHMARK_MAIN();
