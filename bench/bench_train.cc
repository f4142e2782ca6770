// Training throughput of the AvatarPoser trainer on this machine: one Adam step of batch 256 x
// 40 frames for the paper model and the streaming variant (windows/s, ms/step, achieved
// GFLOP/s), against the measured sgemm rate of libtorch's BLAS (torch::mm) and of oneDNN's
// sgemm that the trainer uses on the CPU. Threads: AP_BENCH_THREADS (default 2).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdlib>

#include "bench_main.h"
#include "offline/train/model.h"
#include "offline/train/synthetic_source.h"
#include "offline/train/trainer.h"

namespace {

int Threads() {
  const char* t = std::getenv("AP_BENCH_THREADS");
  return t ? std::atoi(t) : 2;
}

void Setup() {
  static bool done = [] {
    ap::TuneMallocForTraining();
    torch::set_num_threads(Threads());
    return true;
  }();
  (void)done;
}

// Matrix-product FLOPs of one training window (forward, plus twice that for the backward).
double TrainFlopsPerWindow(const ap::ModelConfig& m) {
  const double T = m.window, D = m.d_model, F = m.input_dim, ff = m.ff;
  const double full_layer = T * 2 * (4 * D * D + 2 * D * ff) + 2 * 2 * T * T * D;
  const double last_layer = T * 2 * (2 * D * D) + 2 * (2 * D * D + 2 * D * ff) + 2 * 2 * T * D;
  const double heads = 2 * (D * m.stabilizer_hidden + m.stabilizer_hidden * 6 +
                            D * m.decoder_hidden + m.decoder_hidden * 126);
  double fwd = 2 * T * F * D;
  if (m.causal() || !m.last_frame_fast_path)
    fwd += m.layers * full_layer + (m.causal() ? T : 1) * heads;
  else
    fwd += (m.layers - 1) * full_layer + last_layer + heads;
  return 3 * fwd;
}

void BM_TorchMm1024(benchmark::State& state) {
  Setup();
  torch::Tensor a = torch::randn({1024, 1024}), b = torch::randn({1024, 1024});
  for (auto _ : state) benchmark::DoNotOptimize(torch::mm(a, b));
  state.counters["GFLOP/s"] = benchmark::Counter(
      2.0 * 1024 * 1024 * 1024 * double(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TorchMm1024)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_OneDnnSgemm1024(benchmark::State& state) {
  Setup();
  if (!ap::FastGemmAvailable()) {
    state.SkipWithError("dnnl_sgemm not found");
    return;
  }
  ap::SetFastGemm(true);
  torch::NoGradGuard ng;
  torch::Tensor a = torch::randn({1024, 1024}), w = torch::randn({1024, 1024}),
                b = torch::zeros({1024});
  for (auto _ : state) benchmark::DoNotOptimize(ap::LinearOp(a, w, b));
  state.counters["GFLOP/s"] = benchmark::Counter(
      2.0 * 1024 * 1024 * 1024 * double(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_OneDnnSgemm1024)->Unit(benchmark::kMillisecond)->MinTime(2.0);

void TrainStep(benchmark::State& state, ap::Variant variant) {
  Setup();
  ap::ModelConfig m;
  m.variant = variant;
  ap::LossConfig w;
  const int B = 256, T = m.window;
  ap::SetFastGemm(state.range(0) != 0);
  torch::manual_seed(1);
  ap::AvatarPoserNet net(m);
  net->train();
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-4));
  ap::TorchFk fk(torch::kCPU);
  ap::SyntheticWindowSource src(32, 400, 7);
  torch::Tensor f = torch::empty({B, T, 54}), t = torch::empty({B, T, 132});
  std::uint64_t next = 0;  // the next window of the source's stream
  {  // one untimed warm-up step: oneDNN kernel generation and first-touch allocations
    src.Sample(next, B, T, f.data_ptr<float>(), t.data_ptr<float>());
    torch::Tensor pred = net->forward(f);
    torch::Tensor target = m.causal() ? t.reshape({-1, 132}) : t.select(1, T - 1);
    if (m.causal()) pred = pred.reshape({-1, 132});
    opt.zero_grad();
    ap::AvatarPoserLoss(pred, target, w, fk, ap::ModelArch{}).total.backward();
    opt.step();
  }
  using Clock = std::chrono::steady_clock;
  double phase[5] = {0, 0, 0, 0, 0};  // sample, forward, loss, backward, optimizer
  for (auto _ : state) {
    auto t0 = Clock::now();
    next += B;
    src.Sample(next, B, T, f.data_ptr<float>(), t.data_ptr<float>());
    auto t1 = Clock::now();
    torch::Tensor pred = net->forward(f);
    auto t2 = Clock::now();
    torch::Tensor target = m.causal() ? t.reshape({-1, 132}) : t.select(1, T - 1);
    if (m.causal()) pred = pred.reshape({-1, 132});
    ap::LossParts l = ap::AvatarPoserLoss(pred, target, w, fk, ap::ModelArch{});
    auto t3 = Clock::now();
    opt.zero_grad();
    l.total.backward();
    auto t4 = Clock::now();
    opt.step();
    auto t5 = Clock::now();
    const Clock::time_point ts[6] = {t0, t1, t2, t3, t4, t5};
    for (int i = 0; i < 5; ++i)
      phase[i] += std::chrono::duration<double, std::milli>(ts[i + 1] - ts[i]).count();
  }
  const char* names[5] = {"ms_sample", "ms_forward", "ms_loss", "ms_backward", "ms_adam"};
  for (int i = 0; i < 5; ++i) state.counters[names[i]] = phase[i] / double(state.iterations());
  ap::SetFastGemm(true);
  const double flops = TrainFlopsPerWindow(m);
  state.counters["windows/s"] =
      benchmark::Counter(double(state.iterations()) * B, benchmark::Counter::kIsRate);
  state.counters["GFLOP/s"] =
      benchmark::Counter(double(state.iterations()) * B * flops / 1e9, benchmark::Counter::kIsRate);
  state.counters["MFLOP/window"] = flops / 1e6;
  state.counters["params"] = double(net->ParameterCount());
}

void BM_TrainStepPaper(benchmark::State& s) { TrainStep(s, ap::Variant::kPaper); }
void BM_TrainStepStreaming(benchmark::State& s) { TrainStep(s, ap::Variant::kStreaming); }
// Arg: 1 = oneDNN sgemm (the trainer's default), 0 = libtorch's own BLAS path (slow here).
BENCHMARK(BM_TrainStepPaper)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();
BENCHMARK(BM_TrainStepStreaming)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(5.0)
    ->UseRealTime();
BENCHMARK(BM_TrainStepPaper)->Arg(0)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();

}  // namespace

int main(int argc, char** argv) { return ap::bench::Main(argc, argv); }
