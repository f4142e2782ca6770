// Arm IK cost per frame (both arms, one core) of each method (and the pelvis-tracker placement,
// SpineIkJob), and the wrist error it reaches, on
// a network-like case: random poses with lowered arms and bent elbows as the truth, and a
// "prediction" whose spine3, collars, shoulders and elbows are off by a few degrees so the
// wrists miss the truth wrists (the targets) by about 5 cm on average.
// Counters: err_before_mm / err_after_mm (mean over both wrists of 512 frames), max_before_mm,
// max_after_mm, iters (mean iterations per frame; LM: the larger of the two arms).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <random>
#include <vector>

#include "bench_main.h"
#include "core/skeleton.h"
#include "runtime/ik.h"

namespace {

using ap::Mat3;
using ap::Vec3;

constexpr int kFrames = 512;

struct Frame {
  std::vector<Mat3> net;  // 22 local rotations
  Vec3 root;
  Vec3 target[2];
  Mat3 target_rot[2];
};

std::vector<Mat3> TruthPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 0.25);
  std::uniform_real_distribution<double> bend(0.3, 1.8), lower(0.4, 1.2);
  std::vector<Mat3> L(22);
  for (auto& m : L) m = ap::AxisAngleToMatrix(Vec3(n(rng), n(rng), n(rng)));
  L[16] = ap::AxisRotation(2, -lower(rng)) * L[16];
  L[17] = ap::AxisRotation(2, lower(rng)) * L[17];
  L[18] = ap::AxisRotation(1, -bend(rng)) * L[18];
  L[19] = ap::AxisRotation(1, bend(rng)) * L[19];
  return L;
}

double MeanError(const std::vector<Frame>& frames) {
  double sum = 0;
  for (const Frame& f : frames) {
    std::vector<Mat3> R(22);
    std::vector<Vec3> p(22);
    ap::ForwardKinematics(ap::Smpl22(), f.net.data(), &f.root, 1, R.data(), p.data());
    sum += (p[20] - f.target[0]).norm() + (p[21] - f.target[1]).norm();
  }
  return sum / (2.0 * static_cast<double>(frames.size()));
}

// Noise on the upper-body joints scaled so the mean wrist error is ~5 cm.
std::vector<Frame> MakeFrames(double sigma) {
  std::mt19937 rng(2024);
  std::normal_distribution<double> n(0, 1);
  std::vector<Frame> frames(kFrames);
  for (Frame& f : frames) {
    const std::vector<Mat3> truth = TruthPose(rng);
    f.root = Vec3(0, 0.9, 0);
    std::vector<Mat3> R(22);
    std::vector<Vec3> p(22);
    ap::ForwardKinematics(ap::Smpl22(), truth.data(), &f.root, 1, R.data(), p.data());
    f.target[0] = p[20];
    f.target[1] = p[21];
    f.target_rot[0] = R[20];
    f.target_rot[1] = R[21];
    f.net = truth;
    for (int j : {9, 13, 14, 16, 17, 18, 19})
      f.net[j] = ap::AxisAngleToMatrix(Vec3(sigma * Vec3(n(rng), n(rng), n(rng)))) * f.net[j];
  }
  return frames;
}

const std::vector<Frame>& Frames() {
  static const std::vector<Frame> frames = [] {
    double sigma = 0.05;
    for (int i = 0; i < 4; ++i) sigma *= 0.05 / MeanError(MakeFrames(sigma));
    return MakeFrames(sigma);
  }();
  return frames;
}

ap::ArmIkJob Job(const Frame& f, Mat3* L, ap::IkMethod method) {
  ap::ArmIkJob job;
  job.skeleton = &ap::Smpl22();
  job.local_rotations = L;
  job.root_translation = f.root;
  job.target_wrist[0] = f.target[0];
  job.target_wrist[1] = f.target[1];
  job.method = method;
  return job;
}

// Times `configure`d jobs over the frames, then reports the errors reached on all frames.
template <typename Configure>
void RunIk(benchmark::State& state, ap::IkMethod method, Configure configure) {
  const std::vector<Frame>& frames = Frames();
  Mat3 L[22];
  std::size_t i = 0;
  for (auto _ : state) {
    const Frame& f = frames[i++ % frames.size()];
    std::copy(f.net.begin(), f.net.end(), L);
    ap::ArmIkJob job = Job(f, L, method);
    configure(&job, f);
    ap::IkResult res;
    benchmark::DoNotOptimize(job.Run(&res));
    benchmark::DoNotOptimize(L[16]);
  }
  double before = 0, after = 0, worst = 0, worst_before = 0;
  int iters = 0;
  for (const Frame& f : frames) {
    std::copy(f.net.begin(), f.net.end(), L);
    ap::ArmIkJob job = Job(f, L, method);
    configure(&job, f);
    ap::IkResult res;
    if (!job.Run(&res)) {
      state.SkipWithError("ArmIkJob::Run failed");
      return;
    }
    for (int s = 0; s < 2; ++s) {
      before += res.error_before[s];
      after += res.error_after[s];
      worst = std::max(worst, res.error_after[s]);
      worst_before = std::max(worst_before, res.error_before[s]);
    }
    iters += res.iterations;
  }
  const double n = 2.0 * static_cast<double>(frames.size());
  state.counters["err_before_mm"] = 1e3 * before / n;
  state.counters["err_after_mm"] = 1e3 * after / n;
  state.counters["max_after_mm"] = 1e3 * worst;
  state.counters["max_before_mm"] = 1e3 * worst_before;
  state.counters["iters"] = iters / static_cast<double>(frames.size());
}

void BM_CopyOnly(benchmark::State& state) {
  const std::vector<Frame>& frames = Frames();
  Mat3 L[22];
  std::size_t i = 0;
  for (auto _ : state) {
    const Frame& f = frames[i++ % frames.size()];
    std::copy(f.net.begin(), f.net.end(), L);
    benchmark::DoNotOptimize(L[16]);
  }
}
BENCHMARK(BM_CopyOnly);

void BM_IkAnalytic(benchmark::State& state) {
  RunIk(state, ap::IkMethod::kAnalytic, [](ap::ArmIkJob*, const Frame&) {});
}
BENCHMARK(BM_IkAnalytic);

void BM_IkAnalyticWristRotation(benchmark::State& state) {
  RunIk(state, ap::IkMethod::kAnalytic, [](ap::ArmIkJob* job, const Frame& f) {
    job->target_wrist_rotation[0] = &f.target_rot[0];
    job->target_wrist_rotation[1] = &f.target_rot[1];
  });
}
BENCHMARK(BM_IkAnalyticWristRotation);

void BM_IkAnalyticCollars(benchmark::State& state) {
  RunIk(state, ap::IkMethod::kAnalytic,
        [](ap::ArmIkJob* job, const Frame&) { job->use_collars = true; });
}
BENCHMARK(BM_IkAnalyticCollars);

// Args: iterations, learning rate x 1e4 (10 = the paper's 1e-3, 1000 = the code's 0.1).
void BM_IkAdam(benchmark::State& state) {
  const int iterations = static_cast<int>(state.range(0));
  const double lr = static_cast<double>(state.range(1)) * 1e-4;
  RunIk(state, ap::IkMethod::kAdam, [&](ap::ArmIkJob* job, const Frame&) {
    job->iterations = iterations;
    job->learning_rate = lr;
  });
}
BENCHMARK(BM_IkAdam)
    ->ArgNames({"iters", "lr_e4"})
    ->Args({5, 10})
    ->Args({5, 1000})
    ->Args({5, 100})
    ->Args({50, 100});

// Arg: maximum iterations.
void BM_IkLevenbergMarquardt(benchmark::State& state) {
  const int iterations = static_cast<int>(state.range(0));
  RunIk(state, ap::IkMethod::kLevenbergMarquardt,
        [&](ap::ArmIkJob* job, const Frame&) { job->lm_iterations = iterations; });
}
BENCHMARK(BM_IkLevenbergMarquardt)->ArgName("max_iters")->Arg(3)->Arg(10);

// The pelvis-tracker placement (SpineIkJob) on the same frames: the targets are the truth pose's
// pelvis and head, the prediction's spine is off by a few degrees. Counter: pelvis_err_mm, the
// mean distance the pelvis is left from its target (the difference in spine reach).
void BM_SpineIk(benchmark::State& state) {
  const std::vector<Frame>& frames = Frames();
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 0.1);
  struct Targets {
    Vec3 pelvis, head;
    Mat3 pelvis_rot;
  };
  std::vector<Targets> targets;
  for (const Frame& f : frames) {
    std::vector<Mat3> truth = f.net;
    for (int j : {0, 3, 6, 9})
      truth[j] = ap::AxisAngleToMatrix(Vec3(n(rng), n(rng), n(rng))) * truth[j];
    std::vector<Mat3> R(22);
    std::vector<Vec3> p(22);
    ap::ForwardKinematics(ap::Smpl22(), truth.data(), &f.root, 1, R.data(), p.data());
    targets.push_back({p[0], p[15], R[0]});
  }
  Mat3 L[22];
  Vec3 root;
  const auto job_for = [&](std::size_t k) {
    std::copy(frames[k].net.begin(), frames[k].net.end(), L);
    ap::SpineIkJob job;
    job.skeleton = &ap::Smpl22();
    job.local_rotations = L;
    job.root_translation = &root;
    job.target_pelvis = targets[k].pelvis;
    job.target_pelvis_rotation = targets[k].pelvis_rot;
    job.target_head = targets[k].head;
    return job;
  };
  std::size_t i = 0;
  for (auto _ : state) {
    const ap::SpineIkJob job = job_for(i++ % frames.size());
    benchmark::DoNotOptimize(job.Run());
    benchmark::DoNotOptimize(L[3]);
  }
  double err = 0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    double e = 0;
    if (!job_for(k).Run(&e)) {
      state.SkipWithError("SpineIkJob::Run failed");
      return;
    }
    err += e;
  }
  state.counters["pelvis_err_mm"] = 1e3 * err / static_cast<double>(frames.size());
}
BENCHMARK(BM_SpineIk);

}  // namespace

int main(int argc, char** argv) { return ap::bench::Main(argc, argv); }
