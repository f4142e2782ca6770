// Our engine's side of the ONNX tests and bench (tests/onnx, docs/onnx.md): the tracker features
// of a real take (CMU 01_01, retargeted as in test_precision_take) and the network's outputs on
// them, written for onnxruntime and PyTorch to reproduce; and the engine's times for the same
// computations.
//   onnx_reference dump MODEL OUTDIR   float32 .f32 files and reference.json (shapes) in OUTDIR
//   onnx_reference bench MODEL         "full-window PRECISION MS" and "streaming-step PRECISION
//                                      MS" per call (a 40-frame window; a step on a full cache),
//                                      CPU time, best of 5, at f32 and the precisions this CPU
//                                      runs fast
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "offline/dataset.h"
#include "offline/take_trackers.h"
#include "runtime/features.h"
#include "runtime/network.h"

namespace {

constexpr const char* kTake = "/usr/share/assimp/models/BVH/01_01.bvh";
constexpr int kWindows = 8;         // full windows, ending at frames spread over the take
constexpr int kShortFrames = 10;    // one growing window (the stream's start)
constexpr int kStreamFrames = 150;  // streaming steps: the cache fills (40) and slides
constexpr int kLateStart = 20;      // a second stream over the same frames from this one on

ap::PoseNetwork LoadF32(const std::string& model) {
  ap::LoadOptions o;
  o.precision = ap::kernels::Precision::kF32;
  return ap::PoseNetwork::Load(model, o);
}

void Write(const std::string& path, const std::vector<float>& v) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()),
          static_cast<std::streamsize>(v.size() * sizeof(float)));
  if (!f) throw ap::Error(path + ": cannot write");
}

int Dump(const std::string& model, const std::string& dir) {
  ap::PoseNetwork net = LoadF32(model);
  const int F = net.input_dim(), W = net.window(), O = net.output_dim();
  if (F != ap::FeatureDim(3)) throw ap::Error(model + ": the take gives three trackers' features");
  const ap::SequenceArrays s = ap::MakeSequence(ap::TrackersFromBvh(kTake).body, "01_01", 3);
  const int frames = static_cast<int>(s.frames);
  if (frames < W + kStreamFrames) throw ap::Error(std::string(kTake) + ": too short");
  const float* x = s.features.data();
  std::vector<float> windows, window_out(static_cast<std::size_t>(kWindows * O)), targets;
  for (int i = 0; i < kWindows; ++i) {
    const int end = W + i * (frames - W) / kWindows;  // one past the window's last frame
    windows.insert(windows.end(), x + (end - W) * F, x + end * F);
    net.Forward(x + (end - W) * F, W, window_out.data() + i * O);
    const float* target = s.targets.data() + (end - 1) * ap::kTargetDim;
    targets.insert(targets.end(), target, target + ap::kTargetDim);
  }
  const int start = frames / 3;  // mid-take
  std::vector<float> short_window(x + start * F, x + (start + kShortFrames) * F),
      short_out(static_cast<std::size_t>(O));
  net.Forward(short_window.data(), kShortFrames, short_out.data());
  std::vector<float> stream_in(x + start * F, x + (start + kStreamFrames) * F),
      stream_out(static_cast<std::size_t>(kStreamFrames * O));
  ap::PoseNetwork::Stream stream = net.NewStream();  // the layer cache for the causal variant
  for (int t = 0; t < kStreamFrames; ++t)
    stream.Push(stream_in.data() + t * F, stream_out.data() + t * O);
  std::vector<float> late_out(static_cast<std::size_t>((kStreamFrames - kLateStart) * O));
  ap::PoseNetwork::Stream late = net.NewStream();
  for (int t = kLateStart; t < kStreamFrames; ++t)
    late.Push(stream_in.data() + t * F, late_out.data() + (t - kLateStart) * O);
  Write(dir + "/windows.f32", windows);
  Write(dir + "/window_out.f32", window_out);
  Write(dir + "/window_targets.f32", targets);  // the take's own pose at each window's end
  Write(dir + "/short_window.f32", short_window);
  Write(dir + "/short_out.f32", short_out);
  Write(dir + "/stream_in.f32", stream_in);
  Write(dir + "/stream_out.f32", stream_out);
  Write(dir + "/late_out.f32", late_out);
  const ap::NetworkConfig& c = net.config();
  const nlohmann::json j = {{"model", model},
                            {"take", kTake},
                            {"input_dim", F},
                            {"window", W},
                            {"output_dim", O},
                            {"layers", c.layers},
                            {"d_model", c.d_model},
                            {"windows", kWindows},
                            {"short_frames", kShortFrames},
                            {"stream_frames", kStreamFrames},
                            {"late_start", kLateStart}};
  std::ofstream(dir + "/reference.json") << j.dump(2) << "\n";
  std::printf("wrote %s: %d windows of %d frames, a %d-frame window, %d streaming steps of %s\n",
              dir.c_str(), kWindows, W, kShortFrames, kStreamFrames, model.c_str());
  return 0;
}

// This process's CPU time in ms: unlike the wall clock, it does not count the time other
// processes of a shared machine hold the core (ort.mjs measures the same).
double CpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

// Best of 5 rounds of `n` calls of f, in CPU ms per call.
template <class Fn>
double BestMs(int n, Fn f) {
  double best = 1e30;
  for (int round = 0; round < 5; ++round) {
    const double t0 = CpuMs();
    for (int i = 0; i < n; ++i) f(i);
    best = std::min(best, (CpuMs() - t0) / n);
  }
  return best;
}

// The engine at each precision this CPU runs fast (f32 always), as onnxruntime runs the graphs.
int Bench(const std::string& model) {
  for (const ap::kernels::Precision p :
       {ap::kernels::Precision::kF32, ap::kernels::Precision::kBF16,
        ap::kernels::Precision::kInt8}) {
    if (!ap::kernels::HasFastPrecision(p)) continue;
    ap::LoadOptions o;
    o.precision = p;
    ap::PoseNetwork net = ap::PoseNetwork::Load(model, o);
    const int F = net.input_dim(), W = net.window(), frames = 64;
    std::vector<float> x(static_cast<std::size_t>((W + frames) * F)), out(net.output_dim());
    for (std::size_t i = 0; i < x.size(); ++i)
      x[i] = 0.5f * std::sin(0.37f * static_cast<float>(i));
    const double full =
        BestMs(200, [&](int i) { net.Forward(x.data() + (i % frames) * F, W, out.data()); });
    ap::PoseNetwork::Stream stream = net.NewStream();
    for (int t = 0; t < W; ++t) stream.Push(x.data() + t * F, out.data());
    const double step =
        BestMs(1000, [&](int i) { stream.Push(x.data() + (i % frames) * F, out.data()); });
    const char* name = ap::kernels::PrecisionName(p);
    std::printf("full-window %s %.4f\nstreaming-step %s %.4f\n", name, full, name, step);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  try {
    if (mode == "dump" && argc == 4) return Dump(argv[2], argv[3]);
    if (mode == "bench" && argc == 3) return Bench(argv[2]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "onnx_reference: %s\n", e.what());
    return 1;
  }
  std::fprintf(stderr, "usage: onnx_reference dump MODEL OUTDIR | bench MODEL\n");
  return 2;
}
