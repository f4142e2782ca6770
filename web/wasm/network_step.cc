// TimeNetworkStep; see network_step.h.
#include "network_step.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "avatarposer/avatarposer.h"
#include "core/error.h"
#include "runtime/network.h"

namespace ap {
namespace web {

namespace {
constexpr int kRounds = 5;
}  // namespace

double TimeNetworkStep(const std::string& weights, std::optional<kernels::Precision> precision,
                       int steps) {
  if (steps < 1) throw Error("TimeNetworkStep: steps must be at least 1");
  LoadOptions load;
  load.precision = precision;
  const PoseNetwork net = PoseNetwork::Load(weights, load);
  PoseNetwork::Stream stream = net.NewStream();
  const int f = net.input_dim(), frames = 64;
  std::vector<float> x(static_cast<std::size_t>(frames * f)), out(PoseNetwork::kMaxOutputDim);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = 0.5f * std::sin(0.37f * static_cast<float>(i));
  for (int t = 0; t < net.window(); ++t) stream.Push(x.data() + (t % frames) * f, out.data());
  double best = 0;
  for (int round = 0; round < kRounds; ++round) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int t = 0; t < steps; ++t) stream.Push(x.data() + (t % frames) * f, out.data());
    const std::chrono::duration<double> dt = std::chrono::steady_clock::now() - t0;
    best = round == 0 ? dt.count() : std::min(best, dt.count());
  }
  return best / steps;
}

namespace {
// bench.mjs's swinging() (the same motion).
void Swinging(int k, ap_tracker t[3]) {
  const double s = std::sin(k / 20.0), c = std::cos(k / 25.0);
  const double p[3][3] = {{0.05 * s, 1.5 + 0.02 * c, 0.1 * s},
                          {0.6 - 0.2 * c, 1.3 + 0.1 * s, 0.2 * s},
                          {-0.6 + 0.2 * s, 1.3 - 0.1 * c, -0.2 * s}};
  for (int i = 0; i < 3; ++i) {
    for (int a = 0; a < 3; ++a) t[i].position[a] = static_cast<float>(p[i][a]);
    const double q[4] = {i == 0 ? std::cos(0.1 * s) : 1, 0, i == 0 ? std::sin(0.1 * s) : 0, 0};
    for (int a = 0; a < 4; ++a) t[i].rotation[a] = static_cast<float>(q[a]);
    t[i].valid = 1;
  }
}
}  // namespace

double TimeEngineFrame(const std::string& weights, int precision, int steps) {
  if (steps < 1) throw Error("TimeEngineFrame: steps must be at least 1");
  ap_options o;
  ap_options_default(&o);
  o.precision = precision;
  char err[512];
  ap_engine* e = ap_engine_create(weights.c_str(), &o, err, sizeof err);
  if (!e) throw Error(err);
  ap_tracker t[3];
  ap_pose pose;
  for (int k = 0; k < 100; ++k) {
    Swinging(k, t);
    ap_engine_push(e, k / 60.0, t, 3);
  }
  double best = 0;
  for (int round = 0, k = 100; round < kRounds; ++round) {
    long frames = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i, ++k) {
      Swinging(k, t);
      frames += ap_engine_push(e, k / 60.0, t, 3);
      ap_engine_get_pose(e, &pose);
    }
    const std::chrono::duration<double> dt = std::chrono::steady_clock::now() - t0;
    if (frames < 1) {
      ap_engine_destroy(e);
      throw Error("TimeEngineFrame: no model frames came out");
    }
    const double each = dt.count() / static_cast<double>(frames);
    best = round == 0 ? each : std::min(best, each);
  }
  ap_engine_destroy(e);
  return best;
}

}  // namespace web
}  // namespace ap
