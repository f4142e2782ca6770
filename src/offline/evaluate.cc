// Evaluation by streaming replay; see evaluate.h.
#include "offline/evaluate.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/features.h"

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

void TwistTrackerFrames(std::vector<TrackerFrame>* frames, std::vector<Vec3>* local_aa, int n,
                        double twist_deg) {
  if (twist_deg == 0) return;
  const std::vector<int>& joints = TrackerJoints(n);
  for (std::size_t f = 0; f < frames->size(); ++f) {
    TrackerFrame& fr = (*frames)[f];
    for (int i = 0; i < n; ++i) {
      const int j = joints[static_cast<std::size_t>(i)];
      if (!IsLeafTracker(j)) continue;
      const double angle = twist_deg * kPi / 180 * std::sin(2 * kPi * fr.time / (3 + i));
      const Mat3 R = LeafTwist(j, angle);
      fr.trackers[i].rotation = Quat(fr.trackers[i].rotation.toRotationMatrix() * R);
      Vec3& aa = (*local_aa)[f * 22 + static_cast<std::size_t>(j)];
      aa = MatrixToAxisAngle(Mat3(AxisAngleToMatrix(aa) * R));
    }
  }
}

namespace {

// The first pass's model outputs of one sequence, and the inputs that produced them.
struct Recording {
  int feature_dim = 0, output_dim = 0;
  SmoothingParams smoothing;  // the model's own output filter
  std::vector<float> features, outputs;
};

// The method's model, logging every frame.
class RecordingModel : public FrameModel {
 public:
  RecordingModel(std::unique_ptr<FrameModel> model, Recording* log)
      : model_(std::move(model)), log_(log) {
    log_->feature_dim = 18 * model_->num_trackers();
    log_->output_dim = model_->output_dim();
    log_->smoothing = model_->smoothing();
  }
  int num_trackers() const override { return model_->num_trackers(); }
  int output_dim() const override { return model_->output_dim(); }
  SmoothingParams smoothing() const override { return model_->smoothing(); }
  void Reset() override { model_->Reset(); }
  void Push(const float* features, float* out) override {
    model_->Push(features, out);
    log_->features.insert(log_->features.end(), features, features + log_->feature_dim);
    log_->outputs.insert(log_->outputs.end(), out, out + log_->output_dim);
  }

 private:
  std::unique_ptr<FrameModel> model_;
  Recording* log_;
};

// Plays a recording back. The engine feeds it the same tracker features as in the recorded
// pass (IK never changes the model's input); it checks that they are, frame by frame.
class ReplayModel : public FrameModel {
 public:
  explicit ReplayModel(const Recording& log) : log_(log) {}
  int num_trackers() const override { return log_.feature_dim / 18; }
  int output_dim() const override { return log_.output_dim; }
  SmoothingParams smoothing() const override { return log_.smoothing; }
  void Reset() override {}  // the recorded outputs already hold the effect of every reset
  void Push(const float* features, float* out) override {
    const std::size_t D = static_cast<std::size_t>(log_.feature_dim);
    const std::size_t O = static_cast<std::size_t>(log_.output_dim);
    if ((next_ + 1) * O > log_.outputs.size())
      throw Error("replay: more model frames than in the recorded pass");
    if (std::memcmp(features, &log_.features[next_ * D], D * sizeof(float)) != 0)
      throw Error("replay: the model input of frame " + std::to_string(next_) +
                  " differs from the recorded pass");
    std::memcpy(out, &log_.outputs[next_ * O], O * sizeof(float));
    ++next_;
  }

 private:
  const Recording& log_;
  std::size_t next_ = 0;
};

// Streams one sequence through an engine: predicted positions and axis-angle local rotations,
// [frame * 22 + joint]; returns the engine time in nanoseconds.
long long RunEngine(PoseEngine* engine, const std::vector<TrackerFrame>& frames,
                    std::vector<Vec3>* pos, std::vector<Vec3>* aa) {
  pos->clear();
  aa->clear();
  pos->reserve(frames.size() * 22);
  aa->reserve(frames.size() * 22);
  const auto t0 = std::chrono::steady_clock::now();
  for (const TrackerFrame& f : frames) {
    engine->Push(f);
    for (const BodyPose& b : engine->produced())
      for (int j = 0; j < 22; ++j) {
        pos->push_back(b.position[j]);
        aa->push_back(MatrixToAxisAngle(b.local[j]));
      }
  }
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0)
      .count();
}

}  // namespace

std::vector<EvalResult> Evaluate(const FrameModelFactory& make_model,
                                 const std::vector<EngineOptions>& passes, const Dataset& data,
                                 const EvalOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (passes.empty()) throw Error("eval: no passes to run");
  std::vector<std::size_t> order = options.sequences;
  if (order.empty()) {
    order.resize(data.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
  }
  for (std::size_t i : order)
    if (i >= data.size())
      throw Error("eval: sequence index " + std::to_string(i) +
                  " is out of range (the dataset has " + std::to_string(data.size()) + ")");
  if (options.max_sequences && options.max_sequences < order.size())
    order.resize(options.max_sequences);
  const std::size_t N = order.size();
  if (N == 0) throw Error("eval: no sequences to evaluate");
  const std::size_t P = passes.size();
  const double fps = data.info().fps;
  const int n_trackers = data.info().num_trackers;
  std::size_t trace_index = N;
  if (!options.trace.empty()) {
    for (std::size_t i = 0; i < N && trace_index == N; ++i)
      if (data[order[i]].name == options.trace) trace_index = i;
    if (trace_index == N)
      throw Error("eval: trace: no sequence named '" + options.trace + "' among the " +
                  std::to_string(N) + " evaluated (first: '" + (N ? data[order[0]].name : "") +
                  "')");
  }
  std::vector<EvalResult> results(P);
  for (std::size_t p = 0; p < P; ++p) {
    results[p].engine = passes[p];
    results[p].sequences.resize(N);
  }
  std::vector<std::vector<long long>> engine_ns(N, std::vector<long long>(P, 0));
  std::vector<std::string> errors(N);
  std::atomic<std::size_t> next{0}, done{0};
  auto worker = [&] {
    for (std::size_t i; (i = next++) < N;) {
      try {
        const SequenceView& s = data[order[i]];
        auto frames = TrackersFromSequence(s, n_trackers, fps);
        std::vector<Vec3> gt_pos(s.frames * 22), gt_aa(s.frames * 22), pred_pos, pred_aa;
        for (std::size_t k = 0; k < s.frames * 22; ++k) {
          gt_pos[k] = Vec3(s.positions[3 * k], s.positions[3 * k + 1], s.positions[3 * k + 2]);
          gt_aa[k] = Vec3(s.local_aa[3 * k], s.local_aa[3 * k + 1], s.local_aa[3 * k + 2]);
        }
        TwistTrackerFrames(&frames, &gt_aa, n_trackers, options.twist_deg);
        Recording log;
        for (std::size_t p = 0; p < P; ++p) {
          std::unique_ptr<FrameModel> model;
          if (p == 0) {
            model = make_model();
            if (model->num_trackers() != n_trackers)
              throw Error("the method takes " + std::to_string(model->num_trackers()) +
                          " trackers, the dataset has " + std::to_string(n_trackers));
            model = std::make_unique<RecordingModel>(std::move(model), &log);
          } else {
            model = std::make_unique<ReplayModel>(log);
          }
          PoseEngine engine(std::move(model), passes[p]);
          if (i == 0)
            results[p].engine.smoothing = engine.smoothing();  // resolved: the filter used
          engine_ns[i][p] = RunEngine(&engine, frames, &pred_pos, &pred_aa);
          if (pred_pos.size() != gt_pos.size())
            throw Error("the engine produced " + std::to_string(pred_pos.size() / 22) +
                        " frames for " + std::to_string(s.frames));
          results[p].sequences[i] = ComputeMetrics(s.name, pred_pos, gt_pos, pred_aa, gt_aa, fps);
          if (i == trace_index) results[p].trace = ComputeErrorTrace(s.name, pred_pos, gt_pos, fps);
        }
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
      ++done;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, options.threads); ++t) pool.emplace_back(worker);
  while (options.progress && done < N) {
    std::fprintf(stderr, "\reval %zu/%zu sequences", static_cast<std::size_t>(done), N);
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  for (auto& t : pool) t.join();
  if (options.progress) std::fprintf(stderr, "\r%40s\r", "");
  for (std::size_t i = 0; i < N; ++i)
    if (!errors[i].empty()) throw Error("eval: " + data[order[i]].name + ": " + errors[i]);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (std::size_t p = 0; p < P; ++p) {
    EvalResult& r = results[p];
    r.mean = AverageMetrics(r.sequences);
    r.seconds = seconds;
    long long ns = 0;
    for (std::size_t i = 0; i < N; ++i) ns += engine_ns[i][p];
    r.us_per_frame =
        r.mean.frames ? 1e-3 * static_cast<double>(ns) / static_cast<double>(r.mean.frames) : 0;
  }
  return results;
}

namespace {
// The JSON keys of the scalar metrics, written by EvalToJson and read by MetricsFromJson.
struct Field {
  const char* key;
  double SequenceMetrics::*member;
};
constexpr Field kFields[] = {
    {"mpjre_deg", &SequenceMetrics::mpjre_deg},
    {"mpjre_geodesic_deg", &SequenceMetrics::mpjre_geodesic_deg},
    {"mpjpe_cm", &SequenceMetrics::mpjpe_cm},
    {"mpjve_cms", &SequenceMetrics::mpjve_cms},
    {"jitter", &SequenceMetrics::jitter},
    {"jitter_gt", &SequenceMetrics::jitter_gt},
    {"hpe_cm", &SequenceMetrics::hpe_cm},
    {"upe_cm", &SequenceMetrics::upe_cm},
    {"lpe_cm", &SequenceMetrics::lpe_cm},
    {"rootpe_cm", &SequenceMetrics::rootpe_cm},
    {"foot_skate_cms", &SequenceMetrics::foot_skate_cms},
    {"floor_penetration_cm", &SequenceMetrics::floor_penetration_cm},
    {"floor_penetration_gt_cm", &SequenceMetrics::floor_penetration_gt_cm}};

nlohmann::json ToJson(const SequenceMetrics& m) {
  nlohmann::json j = nlohmann::json::object();
  for (const Field& f : kFields) j[f.key] = m.*f.member;
  return j;
}
}  // namespace

SequenceMetrics MetricsFromJson(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where + ": not a JSON object of metrics");
  SequenceMetrics m;
  for (const Field& f : kFields) {
    if (!j.contains(f.key)) throw Error(where + ": no '" + f.key + "'");
    if (!j[f.key].is_number()) throw Error(where + ": '" + f.key + "' is not a number");
    m.*f.member = j[f.key].get<double>();
  }
  if (!j.contains("n_frames") || !j["n_frames"].is_number_unsigned())
    throw Error(where + ": no 'n_frames' (a count)");
  m.frames = j["n_frames"].get<std::size_t>();
  if (j.contains("per_joint_mpjpe_cm")) {
    const auto& pj = j["per_joint_mpjpe_cm"];
    if (!pj.is_array() || pj.size() != 22)
      throw Error(where + ": 'per_joint_mpjpe_cm' must be 22 numbers");
    for (std::size_t k = 0; k < 22; ++k) {
      if (!pj[k].is_number()) throw Error(where + ": 'per_joint_mpjpe_cm' must be 22 numbers");
      m.joint_pe_cm[k] = pj[k].get<double>();
    }
  }
  return m;
}

nlohmann::json EvalToJson(const EvalResult& r, bool per_sequence) {
  nlohmann::json j = ToJson(r.mean);
  j["n_sequences"] = r.sequences.size();
  j["n_frames"] = r.mean.frames;
  j["us_per_frame"] = r.us_per_frame;
  j["ik"] = r.engine.ik ? IkMethodName(r.engine.ik_method) : "off";
  j["smoothing"] = SmoothingToString(r.engine.smoothing.value_or(SmoothingParams{}));
  j["per_joint_mpjpe_cm"] = r.mean.joint_pe_cm;
  j["per_joint_mpjve_cms"] = r.mean.joint_ve_cms;
  j["joints"] = Smpl22().names;
  if (r.trace) {
    j["trace"] = {{"name", r.trace->name},
                  {"fps", r.trace->fps},
                  {"mpjpe_cm", r.trace->mpjpe_cm},
                  {"hpe_cm", r.trace->hpe_cm}};
  }
  if (per_sequence) {
    j["per_sequence"] = nlohmann::json::array();
    for (const auto& s : r.sequences) {
      nlohmann::json e = ToJson(s);
      e["name"] = s.name;
      e["n_frames"] = s.frames;
      j["per_sequence"].push_back(e);
    }
  }
  return j;
}

std::string EvalTable(const EvalResult& r, bool per_sequence) {
  std::ostringstream o;
  char buf[512];
  std::snprintf(buf, sizeof buf, "%-44s %7s %6s %6s %7s %6s %6s %6s %6s %6s %6s %7s %6s %6s\n",
                "sequence", "frames", "MPJRE", "MPJPE", "MPJVE", "Jitter", "JitGT", "H-PE", "U-PE",
                "L-PE", "RootPE", "FootSk", "Floor", "FlrGT");
  o << buf;
  auto row = [&](const SequenceMetrics& m) {
    std::string name = m.name.size() > 44 ? "..." + m.name.substr(m.name.size() - 41) : m.name;
    std::snprintf(buf, sizeof buf,
                  "%-44s %7zu %6.2f %6.2f %7.2f %6.2f %6.2f %6.2f %6.2f %6.2f %6.2f %7.2f %6.2f "
                  "%6.2f\n",
                  name.c_str(), m.frames, m.mpjre_deg, m.mpjpe_cm, m.mpjve_cms, m.jitter,
                  m.jitter_gt, m.hpe_cm, m.upe_cm, m.lpe_cm, m.rootpe_cm, m.foot_skate_cms,
                  m.floor_penetration_cm, m.floor_penetration_gt_cm);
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
