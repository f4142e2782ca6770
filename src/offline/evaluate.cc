// Evaluation by streaming replay; see evaluate.h.
#include "offline/evaluate.h"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/error.h"

namespace ap {

std::vector<TrackerFrame> TrackersFromSequence(const SequenceView& s, int n, double fps) {
  const int D = 18 * n;
  std::vector<TrackerFrame> frames(s.frames);
  for (std::size_t f = 0; f < s.frames; ++f) {
    const float* x = s.features + f * D;
    frames[f].time = static_cast<double>(f) / fps;
    for (int i = 0; i < n; ++i) {
      Vec6 d;
      for (int k = 0; k < 6; ++k) d[k] = x[6 * i + k];
      frames[f].trackers[i].rotation = Quat(SixDToMatrix(d));
      frames[f].trackers[i].position =
          Vec3(x[12 * n + 3 * i], x[12 * n + 3 * i + 1], x[12 * n + 3 * i + 2]);
    }
  }
  return frames;
}

EvalResult Evaluate(const EngineFactory& make_engine, const Dataset& data, int threads,
                    std::size_t max_sequences, bool progress) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t N = max_sequences ? std::min(max_sequences, data.size()) : data.size();
  const double fps = data.info().fps;
  EvalResult r;
  r.sequences.resize(N);
  std::vector<std::string> errors(N);
  std::atomic<std::size_t> next{0}, done{0};
  std::atomic<long long> engine_ns{0}, engine_frames{0};
  auto worker = [&] {
    for (std::size_t i; (i = next++) < N;) {
      try {
        const SequenceView& s = data[i];
        auto engine = make_engine();
        if (engine->num_trackers() != data.info().num_trackers)
          throw Error("the method takes " + std::to_string(engine->num_trackers()) +
                      " trackers, the dataset has " + std::to_string(data.info().num_trackers));
        const auto frames = TrackersFromSequence(s, data.info().num_trackers, fps);
        std::vector<Vec3> pred_pos, pred_aa, gt_pos(s.frames * 22), gt_aa(s.frames * 22);
        pred_pos.reserve(s.frames * 22);
        pred_aa.reserve(s.frames * 22);
        const auto e0 = std::chrono::steady_clock::now();
        for (const TrackerFrame& f : frames) {
          engine->Push(f);
          for (const BodyPose& b : engine->produced())
            for (int j = 0; j < 22; ++j) {
              pred_pos.push_back(b.position[j]);
              pred_aa.push_back(MatrixToAxisAngle(b.local[j]));
            }
        }
        engine_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(
                         std::chrono::steady_clock::now() - e0)
                         .count();
        engine_frames += static_cast<long long>(s.frames);
        if (pred_pos.size() != gt_pos.size())
          throw Error("the engine produced " + std::to_string(pred_pos.size() / 22) +
                      " frames for " + std::to_string(s.frames));
        for (std::size_t k = 0; k < s.frames * 22; ++k) {
          gt_pos[k] = Vec3(s.positions[3 * k], s.positions[3 * k + 1], s.positions[3 * k + 2]);
          gt_aa[k] = Vec3(s.local_aa[3 * k], s.local_aa[3 * k + 1], s.local_aa[3 * k + 2]);
        }
        r.sequences[i] = ComputeMetrics(s.name, pred_pos, gt_pos, pred_aa, gt_aa, fps);
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
      ++done;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(worker);
  while (progress && done < N) {
    std::fprintf(stderr, "\reval %zu/%zu sequences", static_cast<std::size_t>(done), N);
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  for (auto& t : pool) t.join();
  if (progress) std::fprintf(stderr, "\r%40s\r", "");
  for (std::size_t i = 0; i < N; ++i)
    if (!errors[i].empty()) throw Error("eval: " + data[i].name + ": " + errors[i]);
  r.mean = AverageMetrics(r.sequences);
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.us_per_frame = engine_frames
                       ? 1e-3 * static_cast<double>(engine_ns) / static_cast<double>(engine_frames)
                       : 0;
  return r;
}

namespace {
nlohmann::json ToJson(const SequenceMetrics& m) {
  return {{"mpjre_deg", m.mpjre_deg},
          {"mpjre_geodesic_deg", m.mpjre_geodesic_deg},
          {"mpjpe_cm", m.mpjpe_cm},
          {"mpjve_cms", m.mpjve_cms},
          {"jitter", m.jitter},
          {"jitter_gt", m.jitter_gt},
          {"hpe_cm", m.hpe_cm},
          {"upe_cm", m.upe_cm},
          {"lpe_cm", m.lpe_cm},
          {"rootpe_cm", m.rootpe_cm},
          {"foot_skate_cms", m.foot_skate_cms}};
}
}  // namespace

std::string EvalJson(const EvalResult& r, bool per_sequence) {
  nlohmann::json j = ToJson(r.mean);
  j["n_sequences"] = r.sequences.size();
  j["n_frames"] = r.mean.frames;
  j["us_per_frame"] = r.us_per_frame;
  if (per_sequence) {
    j["per_sequence"] = nlohmann::json::array();
    for (const auto& s : r.sequences) {
      nlohmann::json e = ToJson(s);
      e["name"] = s.name;
      e["n_frames"] = s.frames;
      j["per_sequence"].push_back(e);
    }
  }
  return j.dump(2);
}

std::string EvalTable(const EvalResult& r, bool per_sequence) {
  std::ostringstream o;
  char buf[512];
  std::snprintf(buf, sizeof buf, "%-44s %7s %6s %6s %7s %6s %6s %6s %6s %6s %6s %7s\n", "sequence",
                "frames", "MPJRE", "MPJPE", "MPJVE", "Jitter", "JitGT", "H-PE", "U-PE", "L-PE",
                "RootPE", "FootSk");
  o << buf;
  auto row = [&](const SequenceMetrics& m) {
    std::string name = m.name.size() > 44 ? "..." + m.name.substr(m.name.size() - 41) : m.name;
    std::snprintf(buf, sizeof buf,
                  "%-44s %7zu %6.2f %6.2f %7.2f %6.2f %6.2f %6.2f %6.2f %6.2f %6.2f %7.2f\n",
                  name.c_str(), m.frames, m.mpjre_deg, m.mpjpe_cm, m.mpjve_cms, m.jitter,
                  m.jitter_gt, m.hpe_cm, m.upe_cm, m.lpe_cm, m.rootpe_cm, m.foot_skate_cms);
    o << buf;
  };
  if (per_sequence)
    for (const auto& s : r.sequences) row(s);
  SequenceMetrics mean = r.mean;
  mean.name = "mean of " + std::to_string(r.sequences.size()) + " sequences";
  row(mean);
  return o.str();
}

}  // namespace ap
