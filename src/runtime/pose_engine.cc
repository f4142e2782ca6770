// The real-time pose pipeline; see pose_engine.h.
#include "runtime/pose_engine.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/features.h"

namespace ap {

namespace {
bool Finite(const Vec3& v) { return v.allFinite(); }
TrackerSample Blend(const TrackerSample& a, const TrackerSample& b, double t) {
  TrackerSample s;
  s.position = (1 - t) * a.position + t * b.position;
  s.rotation = Slerp(a.rotation, b.rotation, t);
  s.valid = a.valid && b.valid;
  return s;
}
const FrameModel& Checked(const std::unique_ptr<FrameModel>& model) {
  if (!model) throw Error("PoseEngine: no model");
  return *model;
}
// A sample the engine can use: tracked, finite, within kMaxTrackerDistance, a rotation of some
// length (*norm: that length).
bool Usable(const TrackerSample& s, double* norm) {
  *norm = s.rotation.coeffs().stableNorm();  // no overflow for huge coefficients
  return s.valid && Finite(s.position) && s.position.cwiseAbs().maxCoeff() <= kMaxTrackerDistance &&
         s.rotation.coeffs().allFinite() && *norm > 1e-6 && std::isfinite(*norm);
}
}  // namespace

PoseEngine::PoseEngine(std::unique_ptr<FrameModel> model, EngineOptions options)
    : model_(std::move(model)),
      options_(options),
      smoothing_(options.smoothing ? *options.smoothing : Checked(model_).smoothing()),
      smoother_(smoothing_, Checked(model_).output_dim() -
                                (OutputsFootContacts(model_->output_dim()) ? 2 : 0)) {
  if (!(options_.model_fps >= 1 && options_.model_fps <= 1000))
    throw Error("PoseEngine: model_fps must be in [1, 1000], got " +
                std::to_string(options_.model_fps));
  if (!(options_.reset_gap_s > 0 && options_.reset_gap_s <= 60) || !(options_.ease_s > 0))
    throw Error("PoseEngine: reset_gap_s must be in (0, 60] seconds and ease_s positive");
  if (!(std::abs(options_.floor_y) <= kMaxTrackerDistance))
    throw Error("PoseEngine: floor_y must be finite and within " +
                std::to_string(kMaxTrackerDistance) + " m, got " +
                std::to_string(options_.floor_y));
  const int n = model_->num_trackers();
  if (n != 3 && n != 4) throw Error("PoseEngine: the model must take 3 or 4 trackers");
  UseCalibration(options_.calibration);
}

void PoseEngine::UseCalibration(const std::optional<Calibration>& calibration) {
  if (calibration) calibration->Validate();
  calibration_ = calibration;
  if (calibration_) calibration_->floor_height = options_.floor_y;
  options_.calibration = calibration_;
  model_floor_y_ = calibration_ ? 0.0 : options_.floor_y;  // JointsToModel puts it at 0
}

void PoseEngine::SetCalibration(const std::optional<Calibration>& calibration) {
  UseCalibration(calibration);
  Reset();
}

void PoseEngine::BeginTPoseCapture(double seconds) {
  if (!(seconds > 0 && seconds <= 60))
    throw Error("PoseEngine: a T-pose capture lasts (0, 60] seconds, got " +
                std::to_string(seconds));
  tpose_ = {TPoseState::kCapturing, 0, ""};
  tpose_seconds_ = seconds;
  tpose_frames_.clear();
}

bool PoseEngine::CaptureTPose(const TrackerFrame& frame) {
  if (tpose_frames_.empty() || frame.time - tpose_frames_.front().time < tpose_seconds_) {
    TrackerFrame f = frame;
    double norm = 0;
    for (TrackerSample& s : f.trackers) s.valid = Usable(s, &norm);
    tpose_frames_.push_back(f);
    tpose_.frames = static_cast<int>(tpose_frames_.size());
    return true;
  }
  Calibration c = calibration_ ? *calibration_ : Calibration::JointPoses();
  c.floor_height = options_.floor_y;
  try {
    CalibrateFromTPoseCapture(tpose_frames_, &c, model_->num_trackers());
    SetCalibration(c);
    tpose_.state = TPoseState::kDone;
    tpose_.message = "T-pose calibration from " + std::to_string(tpose_frames_.size()) +
                     " frames: head joint " + std::to_string(c.user.head_height) +
                     " m above the floor, wrists " + std::to_string(c.user.wrist_span) +
                     " m apart -> body scale " + std::to_string(c.BodyScale()) + ", arm factor " +
                     std::to_string(c.ArmFactor()) +
                     "; device rotations measured (palms down = identity wrists)" +
                     (model_->num_trackers() > 3 ? "; pelvis tracker measured" : "");
  } catch (const Error& e) {
    tpose_.state = TPoseState::kFailed;
    tpose_.message = e.what();
    Reset();
  }
  tpose_frames_.clear();
  return false;
}

void PoseEngine::Reset() {
  model_->Reset();
  smoother_.Reset();
  plant_ = {};
  pelvis_weight_ = -1;
  started_ = false;
  have_prev_tick_ = false;
  held_ = {};
  ticks_ = 0;
}

void PoseEngine::Sanitize(TrackerFrame* frame) {
  const int n = model_->num_trackers();
  for (int i = 0; i < n; ++i) {
    TrackerSample& s = frame->trackers[i];
    double norm = 0;
    s.valid = Usable(s, &norm);
    if (s.valid && std::abs(norm - 1.0) > 1e-3) ++stats_.renormalised;
    if (s.valid) s.rotation.coeffs() /= norm;
  }
  // Device poses of the user -> joint poses of an SMPL-sized body (the usable samples).
  if (calibration_) *frame = calibration_->Apply(*frame);
  for (int i = 0; i < n; ++i) {
    TrackerSample& s = frame->trackers[i];
    const bool ok = s.valid;
    Held& h = held_[i];
    if (!ok) {
      ++stats_.invalid_samples;
      if (!h.lost) h.lost = true;
      s = h.pose;  // hold the last pose (identity at the origin before any was seen)
      s.valid = false;
      continue;
    }
    if (h.lost && h.have) {  // tracking returned: ease from the held pose
      h.ease_start = frame->time;
      h.ease_from = h.pose;
    }
    h.lost = false;
    h.have = true;
    if (h.ease_start >= 0) {
      const double a = (frame->time - h.ease_start) / options_.ease_s;
      if (a >= 1) {
        h.ease_start = -1;
      } else {
        const TrackerSample target = s;
        s = Blend(h.ease_from, target, std::max(0.0, a));
        s.valid = false;  // still easing: not fully tracked
        h.pose = target;
        h.pose.valid = true;
        continue;
      }
    }
    h.pose = s;
  }
}

int PoseEngine::Push(const TrackerFrame& in) {
  const int due = BeginPush(in);
  float out[FrameModel::kMaxOutputDim];
  for (int k = 0; k < due; ++k) {
    model_->Push(pending_[static_cast<std::size_t>(k)].features, out);
    CompleteTick(k, out);
  }
  return due;
}

int PoseEngine::BeginPush(const TrackerFrame& in) {
  produced_.clear();
  pending_.clear();
  ++stats_.frames_in;
  if (!std::isfinite(in.time) || std::abs(in.time) > kMaxEngineTime) {
    ++stats_.dropped_bad_time;
    return 0;
  }
  if (started_ && in.time <= last_in_.time && last_in_.time - in.time <= options_.reset_gap_s) {
    ++stats_.dropped_backwards;
    return 0;
  }
  if (started_ && std::abs(in.time - last_in_.time) > options_.reset_gap_s) {
    ++stats_.resets;
    const auto held = held_;
    Reset();
    held_ = held;  // keep the last known poses for trackers that are still lost
  }
  if (tpose_.state == TPoseState::kCapturing && CaptureTPose(in)) {
    started_ = true;  // the capture keeps the time order
    last_in_.time = in.time;
    return 0;
  }
  TrackerFrame frame = in;
  Sanitize(&frame);
  if (!started_) {
    started_ = true;
    last_in_ = frame;
    stream_start_ = next_tick_ = frame.time;
    ticks_ = 0;
  }
  // Model frames at next_tick_, next_tick_ + 1/fps, ... up to this frame's time, interpolated
  // between the previous input frame and this one.
  const double dt = 1.0 / options_.model_fps;
  const int n = model_->num_trackers();
  while (next_tick_ <= frame.time + 1e-9) {
    std::array<TrackerSample, 4> at;
    const double span = frame.time - last_in_.time;
    const double a = span > 0 ? std::clamp((next_tick_ - last_in_.time) / span, 0.0, 1.0) : 1.0;
    for (int i = 0; i < n; ++i) at[i] = Blend(last_in_.trackers[i], frame.trackers[i], a);
    BeginTick(next_tick_, at);
    ++ticks_;
    next_tick_ = stream_start_ + static_cast<double>(ticks_) * dt;
  }
  last_in_ = frame;
  return static_cast<int>(pending_.size());
}

const float* PoseEngine::PendingFeatures(int k) const {
  return pending_.at(static_cast<std::size_t>(k)).features;
}

void PoseEngine::BeginTick(double t, const std::array<TrackerSample, 4>& trackers) {
  const int n = model_->num_trackers();
  pending_.emplace_back();
  PendingTick& tick = pending_.back();
  tick.t = t;
  std::array<TrackerPose, 4>& cur = tick.cur;
  std::array<TrackerPose, 4> prev;
  bool& tracking = tick.tracking;
  tracking = true;
  for (int i = 0; i < n; ++i) {
    cur[i].rotation = trackers[i].rotation.toRotationMatrix();
    cur[i].position = trackers[i].position;
    tracking = tracking && trackers[i].valid;
    const TrackerSample& p = have_prev_tick_ ? prev_tick_[i] : trackers[i];
    prev[i].rotation = p.rotation.toRotationMatrix();
    prev[i].position = p.position;
  }
  tick.pelvis_tracked = n > 3 && held_[3].have && !held_[3].lost;  // tracked, or easing back
  prev_tick_ = trackers;
  have_prev_tick_ = true;

  TrackerFeatures(cur.data(), prev.data(), n, tick.features);
}

void PoseEngine::CompleteTick(int k, const float* model_out) {
  const PendingTick& p = pending_.at(static_cast<std::size_t>(k));
  const std::array<TrackerPose, 4>& cur = p.cur;
  float out[FrameModel::kMaxOutputDim];
  std::copy(model_out, model_out + model_->output_dim(), out);
  smoother_.Filter(out, 1.0 / options_.model_fps);

  BodyPose& b = pose_;
  b.time = p.t;
  b.tracking = p.tracking;
  TargetsToLocalRotations(out, b.local.data());
  const Skeleton& skel = Smpl22();
  // Global translation: put the predicted head on the tracked head.
  const Vec3 zero = Vec3::Zero();
  ForwardKinematics(skel, b.local.data(), &zero, 1, b.global.data(), b.position.data());
  b.root_translation = cur[0].position - b.position[smpl::kHead];
  const int dim = model_->output_dim();
  if (OutputsTranslation(dim))  // the model's own pelvis position relative to the head
    b.root_translation +=
        Vec3(out[132], out[133], out[134]) - (b.position[smpl::kPelvis] - b.position[smpl::kHead]);
  if (options_.pelvis_ik && model_->num_trackers() > 3) {
    // The pelvis tracker's share of the placement eases in and out as it is found and lost.
    const double step = options_.ease_s > 0 ? 1.0 / (options_.model_fps * options_.ease_s) : 1.0;
    const double to = p.pelvis_tracked ? 1.0 : 0.0;
    pelvis_weight_ =
        pelvis_weight_ < 0 ? to : std::clamp(to, pelvis_weight_ - step, pelvis_weight_ + step);
    if (pelvis_weight_ > 0) {
      const double w = pelvis_weight_;
      const Vec3 placed_pelvis = b.root_translation + skel.offsets[smpl::kPelvis];  // FK's root
      SpineIkJob spine;
      spine.skeleton = &skel;
      spine.local_rotations = b.local.data();
      spine.root_translation = &b.root_translation;
      spine.target_pelvis = (1 - w) * placed_pelvis + w * cur[3].position;
      spine.target_pelvis_rotation =
          Slerp(MatrixToQuaternion(b.local[0]), MatrixToQuaternion(cur[3].rotation), w)
              .toRotationMatrix();
      spine.target_head = cur[0].position;
      spine.Run();  // Validate only fails on non-finite input, which Sanitize removed
    }
  }
  if (options_.ik) {
    ArmIkJob job;
    job.skeleton = &skel;
    job.local_rotations = b.local.data();
    job.root_translation = b.root_translation;
    job.target_wrist[0] = cur[1].position;
    job.target_wrist[1] = cur[2].position;
    job.method = options_.ik_method;
    if (options_.ik_wrist_rotation) {
      job.target_wrist_rotation[0] = &cur[1].rotation;
      job.target_wrist_rotation[1] = &cur[2].rotation;
    }
    job.Run(nullptr);  // Validate only fails on non-finite targets, which Sanitize removed
  }
  if (options_.floor_ik) {
    FloorIkJob floor;
    floor.skeleton = &skel;
    floor.local_rotations = b.local.data();
    floor.root_translation = b.root_translation;
    floor.floor_y = model_floor_y_;
    floor.Run();
    if (options_.foot_plant) {
      FootPlantJob plant;
      plant.legs = floor;
      plant.dt = 1.0 / options_.model_fps;
      plant.state = &plant_;
      plant.anchor_follow_s = options_.plant_follow_s;
      double stands[2];
      if (OutputsFootContacts(dim)) {
        for (int side = 0; side < 2; ++side)
          stands[side] = 1 / (1 + std::exp(-static_cast<double>(out[dim - 2 + side])));
        plant.stand_probability = stands;
      }
      plant.Run();
      floor.Run();  // a held foot whose pose turns could put its toes through the floor
    }
  }
  ForwardKinematics(skel, b.local.data(), &b.root_translation, 1, b.global.data(),
                    b.position.data());
  if (calibration_) b = calibration_->ToUser(b);
  ++stats_.model_frames;
  produced_.push_back(b);
}

void AppendBodyFrame(const BodyPose& body, Motion* motion) {
  for (int j = 0; j < smpl::kNumJoints; ++j) {
    motion->rotations.push_back(body.local[j]);
    motion->translations.push_back(j == 0 ? body.position[0] : motion->skeleton.offsets[j]);
  }
  ++motion->num_frames;
}

}  // namespace ap
