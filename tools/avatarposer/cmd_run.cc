// avatarposer run: a tracking file (CSV, or a BVH take whose head and hands become the
// trackers) through the runtime pipeline to a full-body SMPL-22 BVH, written as it comes.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>

#include "command.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "engine_flags.h"
#include "io/bvh.h"
#include "offline/metrics.h"
#include "offline/pose_method.h"
#include "offline/take_trackers.h"
#include "runtime/calibration.h"
#include "runtime/tracking_csv.h"
#include "viz/render.h"

namespace {

// --positions written as the frames come: the header, then a line per body (the body's time,
// then x, y, z of each joint), through an AtomicFile in blocks.
class PositionsCsv {
 public:
  explicit PositionsCsv(const std::string& path) : file_(path) {
    text_ = "time";
    for (const std::string& name : ap::Smpl22().names)
      for (const char* c : {"_x", "_y", "_z"}) text_ += "," + name + c;
    text_ += "\n";
  }
  void Append(const ap::BodyPose& b) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6f", b.time);
    text_ += buf;
    for (const ap::Vec3& p : b.position)
      for (int k = 0; k < 3; ++k) {
        std::snprintf(buf, sizeof buf, ",%.7g", p[k]);
        text_ += buf;
      }
    text_ += "\n";
    if (text_.size() >= kBlock) Flush();
  }
  void Commit() {
    Flush();
    file_.Commit();
  }

 private:
  static constexpr std::size_t kBlock = 1 << 20;
  void Flush() {
    file_.Write(text_);
    text_.clear();
  }
  ap::AtomicFile file_;
  std::string text_;
};

ap::tool::Registration reg(
    "run", "Turn tracker poses (CSV, or a BVH take) into a full-body BVH", [](CLI::App& app) {
      struct Args {
        std::string input, out, map = "auto", png, calibration, positions;
        ap::tool::MethodFlags method;
        ap::tool::EngineFlags engine;
        double fps = 0, fps_override = 0;
      };
      auto a = std::make_shared<Args>();
      a->method.Add(app);
      app.add_option("--input", a->input, "tracking CSV (docs/formats.md) or a BVH take")
          ->required();
      app.add_option("--out", a->out, "full-body BVH to write (SMPL-22, metres)")->required();
      app.add_option("--fps", a->fps, "frame rate of the written BVH (default: the model's 60)")
          ->check(ap::tool::FiniteRange(1.0, 1000.0));
      a->engine.Add(app);
      app.add_option("--map", a->map,
                     "joint map of a BVH input (auto, bandai, cmu-daz, cmu-31, FILE)")
          ->capture_default_str();
      app.add_option("--fps-override", a->fps_override,
                     "frame rate of a BVH input whose header is wrong")
          ->check(ap::tool::FiniteRange(1.0, 1000.0));
      app.add_option("--calibration", a->calibration,
                     "a CSV input holds device poses: xr (an OpenXR headset and controller "
                     "grips, ap_calibration_xr_devices) or a calibration JSON "
                     "(configs/calibration.json)");
      app.add_option("--positions", a->positions,
                     "also write the joint positions as CSV: time, then x, y, z of the 22 "
                     "joints (metres), one line per model frame");
      app.add_option("--png", a->png,
                     "BVH input: draw prediction (joints coloured by error, red = 10 cm) next "
                     "to the take's body (orange) at four frames");
      app.footer(
          "Examples:\n"
          "  avatarposer run --input /usr/share/assimp/models/BVH/01_01.bvh --out body.bvh\n"
          "  avatarposer run --method ik-only --input 01_01.bvh --out ik.bvh --png ik.png\n"
          "  avatarposer run --input session.csv --out body.bvh --fps 30");
      return [a] {
        ap::EngineOptions o = a->engine.Options();
        if (a->calibration == "xr")
          o.calibration = ap::Calibration{};
        else if (!a->calibration.empty())
          o.calibration = ap::LoadCalibration(a->calibration);
        const bool bvh_in = std::filesystem::path(a->input).extension() == ".bvh";
        if (!a->calibration.empty() && bvh_in)
          throw ap::tool::UsageError("--calibration needs a CSV input of device poses");
        if (!a->png.empty() && !bvh_in)
          throw ap::tool::UsageError("--png needs a BVH input (the take's body to draw beside)");
        const ap::PoseMethod method = ap::MakePoseMethod(a->method.Options(a->engine.Load()));
        std::unique_ptr<ap::PoseEngine> engine = ap::MakeEngine(method, o);
        // The input frame by frame: a CSV read as it goes, a BVH take whole (its trackers are
        // computed from the whole take, and its body is the ground truth).
        ap::TakeTrackers take;
        std::unique_ptr<ap::TrackingCsvReader> csv;
        ap::TrackerFrame frame;
        bool pending = false;  // `frame` holds the CSV's first frame, read ahead
        std::size_t next = 0;
        const auto next_frame = [&] {
          if (pending) {
            pending = false;
            return true;
          }
          if (csv) return csv->Next(&frame);
          if (next == take.tracking.frames.size()) return false;
          frame = take.tracking.frames[next++];
          return true;
        };
        int num_trackers;
        if (bvh_in) {  // the trackers the method reads (a four-input model's pelvis too)
          take = ap::TrackersFromBvh(a->input, a->map, a->fps_override, engine->num_trackers());
          num_trackers = take.tracking.num_trackers;
        } else {  // the first frame (an error where there is none) says how many trackers
          csv = std::make_unique<ap::TrackingCsvReader>(a->input);
          pending = csv->Next(&frame);
          num_trackers = csv->num_trackers();
        }
        if (engine->num_trackers() != num_trackers)
          throw ap::Error(method.label + " takes " + std::to_string(engine->num_trackers()) +
                          " trackers; " + a->input + " has " + std::to_string(num_trackers));
        // The output as it comes: the BVH at the model's rate and the positions are streamed;
        // the whole take is kept only for --fps (resampled at the end) and for a BVH input's
        // accuracy and --png.
        std::optional<ap::BvhStreamWriter> bvh;
        if (!(a->fps > 0)) {
          ap::BvhWriteOptions wo;
          wo.positions = ap::BvhPositionChannels::kRootOnly;   // AppendBodyFrame's other joints
          bvh.emplace(a->out, ap::Smpl22(), o.model_fps, wo);  //   sit at their offsets
        }
        std::optional<PositionsCsv> positions;
        if (!a->positions.empty()) positions.emplace(a->positions);
        const bool keep = a->fps > 0 || bvh_in;
        ap::Motion out, one;
        out.skeleton = one.skeleton = ap::Smpl22();
        out.fps = one.fps = o.model_fps;
        std::size_t frames_in = 0, frames_out = 0;
        double seconds = 0;
        while (next_frame()) {
          ++frames_in;
          const auto t0 = std::chrono::steady_clock::now();
          engine->Push(frame);
          seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          frames_out += engine->produced().size();
          if (frames_out > ap::kMaxTrackingFrames)
            throw ap::Error(a->input + ": the input makes more than " +
                            std::to_string(ap::kMaxTrackingFrames) +
                            " model frames; split the recording");
          for (const ap::BodyPose& b : engine->produced()) {
            if (keep) ap::AppendBodyFrame(b, &out);
            if (bvh) {
              one.rotations.clear();
              one.translations.clear();
              one.num_frames = 0;
              ap::AppendBodyFrame(b, &one);
              bvh->Append(one);
            }
            if (positions) positions->Append(b);
          }
        }
        if (frames_out == 0) throw ap::Error(a->input + ": no frames came out");
        std::size_t written_frames = frames_out;
        double written_fps = o.model_fps;
        if (bvh) {
          bvh->Commit();
        } else {
          const ap::Motion written = ap::Resample(out, a->fps);
          ap::WriteBvh(a->out, written);
          written_frames = written.num_frames;
          written_fps = written.fps;
        }
        if (positions) positions->Commit();
        std::printf(
            "%s: %zu frames at %g Hz from %zu input frames; %.1f us per model frame "
            "(%s, FK, IK) on one core\n",
            a->out.c_str(), written_frames, written_fps, frames_in,
            1e6 * seconds / static_cast<double>(frames_out), a->method.method.c_str());
        const ap::EngineStats& st = engine->stats();
        if (st.dropped_backwards || st.invalid_samples || st.resets)
          std::printf(
              "input problems handled: %ld frames out of order, %ld lost tracker "
              "samples, %ld stream restarts\n",
              st.dropped_backwards, st.invalid_samples, st.resets);
        if (bvh_in) {  // the take's own body is the ground truth
          const ap::Motion gt = ap::Resample(take.body, o.model_fps);
          const ap::SequenceMetrics m = ap::CompareMotions(a->input, out, gt);
          std::printf(
              "accuracy against the take's own body (%zu frames): MPJPE %.2f cm, MPJRE "
              "%.2f deg, MPJVE %.2f cm/s, hands %.2f cm, lower body %.2f cm, jitter %.2f "
              "(take %.2f)\n",
              m.frames, m.mpjpe_cm, m.mpjre_deg, m.mpjve_cms, m.hpe_cm, m.lpe_cm, m.jitter,
              m.jitter_gt);
          if (!a->png.empty()) {
            ap::RenderOptions ro;
            ro.caption = a->input + ": prediction (blue, joints by error) and take (orange)";
            ro.recenter_each_row = true;  // the take walks about: each row on its body
            ap::WritePng(a->png, ap::RenderComparisonFilmstrip(out, gt, 4, ro));
            std::printf("wrote %s\n", a->png.c_str());
          }
        }
        return 0;
      };
    });
}  // namespace
