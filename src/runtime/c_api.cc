// The C API (include/avatarposer/avatarposer.h) over PoseEngine. Nothing throws across it.
#include "avatarposer/avatarposer.h"

#include <cmath>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/calibration.h"
#include "runtime/coords.h"
#include "runtime/engine_group.h"
#include "runtime/network_model.h"

struct ap_engine {
  std::unique_ptr<ap::PoseEngine> engine;
  std::string error;
};

struct ap_multi {
  std::unique_ptr<ap::EngineGroup> group;
  mutable std::string error;             // also set by the const calls that fail
  std::vector<ap::TrackerFrame> frames;  // sized once: max_users
};

namespace {
void CopyError(const std::string& msg, char* buf, size_t size) {
  if (!buf || size == 0) return;
  const size_t n = std::min(size - 1, msg.size());
  std::memcpy(buf, msg.data(), n);
  buf[n] = '\0';
}
void Store(const ap::Quat& q, float* out) {
  out[0] = static_cast<float>(q.w());
  out[1] = static_cast<float>(q.x());
  out[2] = static_cast<float>(q.y());
  out[3] = static_cast<float>(q.z());
}

// A caller's struct that starts with struct_size: checked, copied. (API 4 is the first with the
// field, so its size is the only one known; a later API also takes the older sizes.)
template <typename T>
T Sized(const T& in, const std::string& who, const char* type) {
  if (in.struct_size != sizeof(T))
    throw ap::Error(who + ": " + type + ".struct_size is " + std::to_string(in.struct_size) +
                    ", not sizeof(" + type + ") = " + std::to_string(sizeof(T)) + " (API version " +
                    std::to_string(AP_API_VERSION) + "): fill it with " + type + "_default first");
  return in;
}

// The engine and load options of ap_options (defaults for NULL); throws ap::Error naming the
// field that is wrong, prefixed by `who`.
std::pair<ap::EngineOptions, ap::LoadOptions> Options(const ap_options* options,
                                                      const std::string& who) {
  ap_options o;
  ap_options_default(&o);
  if (options) o = Sized(*options, who, "ap_options");
  ap::EngineOptions e;
  e.model_fps = o.model_fps;
  e.ik = o.ik != AP_IK_OFF;
  if (o.ik < AP_IK_OFF || o.ik > AP_IK_LM) throw ap::Error(who + ": unknown ik mode");
  e.ik_method = o.ik == AP_IK_ADAM ? ap::IkMethod::kAdam
                : o.ik == AP_IK_LM ? ap::IkMethod::kLevenbergMarquardt
                                   : ap::IkMethod::kAnalytic;
  e.ik_wrist_rotation = o.ik_wrist_rotation != 0;
  e.pelvis_ik = e.ik;  // AP_IK_OFF: the network's pose alone, as in the tools
  e.ease_s = o.ease_s;
  e.reset_gap_s = o.reset_gap_s;
  if (!(e.ease_s > 0) || !(e.reset_gap_s > 0 && e.reset_gap_s <= 60))
    throw ap::Error(who + ": ease_s must be positive and reset_gap_s in (0, 60]");
  if (!(e.model_fps >= 1 && e.model_fps <= 1000))
    throw ap::Error(who + ": model_fps must be in [1, 1000]");
  if (o.smoothing != 0 && o.smoothing != 1)
    throw ap::Error(who + ": smoothing must be 0 (none) or 1 (the model's own)");
  if (o.smoothing == 0) e.smoothing = ap::SmoothingParams{};
  if (o.floor < 0 || o.floor > 2)
    throw ap::Error(who +
                    ": floor must be 0 (off), 1 (feet kept above the floor) or 2 (and planted)");
  if (!std::isfinite(o.floor_y) || std::abs(o.floor_y) > 100)
    throw ap::Error(who + ": floor_y must be a finite height within 100 m");
  e.floor_ik = o.floor >= 1;
  e.foot_plant = o.floor == 2;
  e.floor_y = o.floor_y;
  ap::LoadOptions load;
  switch (o.precision) {
    case AP_PRECISION_AUTO:
      break;
    case AP_PRECISION_F32:
      load.precision = ap::kernels::Precision::kF32;
      break;
    case AP_PRECISION_BF16:
      load.precision = ap::kernels::Precision::kBF16;
      break;
    case AP_PRECISION_INT8:
      load.precision = ap::kernels::Precision::kInt8;
      break;
    default:
      throw ap::Error(who + ": precision must be AP_PRECISION_AUTO, _F32, _BF16 or _INT8");
  }
  return {e, load};
}

// Runs a create call's body: the handle, or NULL with the reason in error[0..error_size).
template <typename Make>
auto Create(const char* who, char* error, size_t error_size, Make make) -> decltype(make()) {
  try {
    auto h = make();
    CopyError("", error, error_size);
    return h;
  } catch (const std::exception& ex) {
    CopyError(ex.what(), error, error_size);
  } catch (...) {
    CopyError(std::string(who) + ": unknown error", error, error_size);
  }
  return nullptr;
}

ap::TrackerFrame Frame(double time_s, const ap_tracker* trackers, int num_trackers) {
  ap::TrackerFrame f;
  f.time = time_s;
  for (int i = 0; i < num_trackers; ++i) {
    const ap_tracker& t = trackers[i];
    f.trackers[i].position = ap::Vec3(t.position[0], t.position[1], t.position[2]);
    f.trackers[i].rotation = ap::Quat(t.rotation[0], t.rotation[1], t.rotation[2], t.rotation[3]);
    f.trackers[i].valid = t.valid != 0;
  }
  return f;
}

std::optional<ap::Calibration> FromC(const ap_calibration* c, const std::string& who) {
  if (!c) return std::nullopt;
  const ap_calibration in = Sized(*c, who, "ap_calibration");
  if (!(in.head_height >= 0) || !(in.wrist_span >= 0))
    throw ap::Error(who + ": head_height and wrist_span must be 0 (unknown) or positive");
  ap::Calibration k = ap::Calibration::JointPoses();
  k.user.head_height = in.head_height;
  k.user.wrist_span = in.wrist_span;
  for (std::size_t i = 0; i < 4; ++i) {
    const float* q = in.device_rotation[i];
    k.devices[i].rotation = ap::Quat(q[0], q[1], q[2], q[3]);
    const float* o = in.device_offset[i];
    k.devices[i].offset = ap::Vec3(o[0], o[1], o[2]);
  }
  try {
    k.Validate();
  } catch (const ap::Error& e) {
    throw ap::Error(who + ": " + e.what());
  }
  return k;
}

void ToC(const ap::Calibration& k, ap_calibration* c) {
  c->struct_size = sizeof(ap_calibration);
  c->head_height = std::max(0.0, k.user.head_height);
  c->wrist_span = std::max(0.0, k.user.wrist_span);
  for (std::size_t i = 0; i < 4; ++i) {
    Store(k.devices[i].rotation.normalized(), c->device_rotation[i]);
    for (int a = 0; a < 3; ++a) c->device_offset[i][a] = static_cast<float>(k.devices[i].offset[a]);
  }
}

int SetCalibration(ap::PoseEngine& e, const ap_calibration* c, std::string* error,
                   const char* who) {
  try {
    e.SetCalibration(FromC(c, who));
    error->clear();
    return 0;
  } catch (const std::exception& ex) {
    *error = ex.what();
    return -1;
  }
}

int GetCalibration(const ap::PoseEngine& e, ap_calibration* c) {
  if (!c || c->struct_size != sizeof(ap_calibration)) return -1;
  ToC(e.calibration() ? *e.calibration() : ap::Calibration::JointPoses(), c);
  return 0;
}

int BeginTPose(ap::PoseEngine& e, double seconds, std::string* error) {
  try {
    e.BeginTPoseCapture(seconds);
    error->clear();
    return 0;
  } catch (const std::exception& ex) {
    *error = ex.what();
    return -1;
  }
}

ap_tpose_state TPoseState(const ap::PoseEngine& e, const char** message) {
  if (message) *message = e.tpose().message.c_str();
  switch (e.tpose().state) {
    case ap::PoseEngine::TPoseState::kCapturing:
      return AP_TPOSE_CAPTURING;
    case ap::PoseEngine::TPoseState::kDone:
      return AP_TPOSE_DONE;
    case ap::PoseEngine::TPoseState::kFailed:
      return AP_TPOSE_FAILED;
    case ap::PoseEngine::TPoseState::kNone:
      break;
  }
  return AP_TPOSE_NONE;
}

// The ap_coords as an ap::Coords; false for a value outside the enum.
bool ToCoords(ap_coords in, ap::Coords* out) {
  switch (in) {
    case AP_COORDS_SMPL:
      *out = ap::Coords::kSmpl;
      return true;
    case AP_COORDS_OPENXR:
      *out = ap::Coords::kOpenXr;
      return true;
    case AP_COORDS_UNITY:
      *out = ap::Coords::kUnity;
      return true;
  }
  return false;
}

void ConvertPoint(ap::Coords c, float* p) {
  const ap::Vec3 v = ap::ConvertPosition(c, ap::Vec3(p[0], p[1], p[2]));
  for (int a = 0; a < 3; ++a) p[a] = static_cast<float>(v[a]);
}

// w, x, y, z in place; the map only flips signs, so the floats are exact.
void ConvertQuat(ap::Coords c, float* q) {
  Store(ap::ConvertRotation(c, ap::Quat(q[0], q[1], q[2], q[3])), q);
}

bool HasUser(const ap_multi* multi, int user) {
  return multi && user >= 0 && user < multi->group->max_users();
}

// HasUser, leaving the reason in the multi's last error when it is false.
bool CheckUser(const ap_multi* multi, int user, const char* who) {
  if (HasUser(multi, user)) return true;
  if (multi)
    multi->error = std::string(who) + ": user " + std::to_string(user) + " is outside 0.." +
                   std::to_string(multi->group->max_users() - 1);
  return false;
}

void StorePose(const ap::BodyPose& b, ap_pose* pose) {
  pose->time = b.time;
  for (int j = 0; j < AP_NUM_JOINTS; ++j) {
    Store(ap::Quat(b.local[j]), pose->local_rotation[j]);
    Store(ap::Quat(b.global[j]), pose->global_rotation[j]);
    for (int c = 0; c < 3; ++c) pose->position[j][c] = static_cast<float>(b.position[j][c]);
  }
  for (int c = 0; c < 3; ++c) pose->root_translation[c] = static_cast<float>(b.root_translation[c]);
  pose->tracking = b.tracking ? 1 : 0;
}
}  // namespace

extern "C" {

void ap_options_default(ap_options* o) {
  if (!o) return;
  const ap::EngineOptions d;
  o->struct_size = sizeof(ap_options);
  o->model_fps = d.model_fps;
  o->ik = AP_IK_ANALYTIC;
  o->ik_wrist_rotation = 0;
  o->ease_s = d.ease_s;
  o->reset_gap_s = d.reset_gap_s;
  o->smoothing = 1;
  o->floor = 0;
  o->floor_y = 0.0;
  o->precision = AP_PRECISION_AUTO;
}

ap_engine* ap_engine_create(const char* weights_path, const ap_options* options, char* error,
                            size_t error_size) {
  return Create("ap_engine_create", error, error_size, [&] {
    if (!weights_path) throw ap::Error("ap_engine_create: weights_path is NULL");
    const auto [e, load] = Options(options, "ap_engine_create");
    auto h = std::make_unique<ap_engine>();
    h->engine = ap::MakeNetworkEngine(weights_path, e, load);
    return h.release();
  });
}

void ap_engine_destroy(ap_engine* engine) { delete engine; }

int ap_engine_num_trackers(const ap_engine* engine) {
  return engine ? engine->engine->num_trackers() : 0;
}

int ap_engine_push(ap_engine* engine, double time_s, const ap_tracker* trackers, int num_trackers) {
  if (!engine) return -1;
  try {
    if (!trackers) throw ap::Error("ap_engine_push: trackers is NULL");
    if (num_trackers != engine->engine->num_trackers())
      throw ap::Error("ap_engine_push: the model takes " +
                      std::to_string(engine->engine->num_trackers()) + " trackers, got " +
                      std::to_string(num_trackers));
    engine->error.clear();
    return engine->engine->Push(Frame(time_s, trackers, num_trackers));
  } catch (const std::exception& ex) {
    engine->error = ex.what();
    return -1;
  }
}

int ap_engine_get_pose(const ap_engine* engine, ap_pose* pose) {
  if (!engine || !pose || !engine->engine->has_pose()) return -1;
  StorePose(engine->engine->pose(), pose);
  return 0;
}

void ap_engine_reset(ap_engine* engine) {
  if (engine) engine->engine->Reset();
}

const char* ap_engine_last_error(const ap_engine* engine) {
  return engine ? engine->error.c_str() : "no engine";
}

int ap_engine_set_calibration(ap_engine* engine, const ap_calibration* calibration) {
  if (!engine) return -1;
  return SetCalibration(*engine->engine, calibration, &engine->error, "ap_engine_set_calibration");
}

int ap_engine_get_calibration(const ap_engine* engine, ap_calibration* calibration) {
  return engine ? GetCalibration(*engine->engine, calibration) : -1;
}

int ap_engine_begin_tpose(ap_engine* engine, double seconds) {
  return engine ? BeginTPose(*engine->engine, seconds, &engine->error) : -1;
}

ap_tpose_state ap_engine_tpose_state(const ap_engine* engine, const char** message) {
  if (!engine) {
    if (message) *message = "no engine";
    return AP_TPOSE_NONE;
  }
  return TPoseState(*engine->engine, message);
}

void ap_calibration_default(ap_calibration* c) {
  if (c) ToC(ap::Calibration::JointPoses(), c);
}

void ap_calibration_xr_devices(ap_calibration* c) {
  if (c) ToC(ap::Calibration{}, c);
}

void ap_calibration_xr_hands(ap_calibration* c) {
  if (c) ToC(ap::Calibration::XrHands(), c);
}

int ap_calibration_set_stature(ap_calibration* c, double stature_m, double arm_span_m) {
  if (!c) return -1;
  try {
    if (arm_span_m < 0) return -1;
    const ap::BodySize s = ap::UserSizeFromStature(stature_m, arm_span_m);
    c->head_height = s.head_height;
    c->wrist_span = std::max(0.0, s.wrist_span);
    return 0;
  } catch (const std::exception&) {
    return -1;
  }
}

ap_multi* ap_multi_create(const char* weights_path, const ap_options* options, int max_users,
                          char* error, size_t error_size) {
  return Create("ap_multi_create", error, error_size, [&] {
    if (!weights_path) throw ap::Error("ap_multi_create: weights_path is NULL");
    const auto [e, load] = Options(options, "ap_multi_create");
    if (max_users < 1 || max_users > 65536)
      throw ap::Error("ap_multi_create: max_users must be in 1..65536, got " +
                      std::to_string(max_users));
    const ap::PoseNetwork net = ap::PoseNetwork::Load(weights_path, load);
    auto h = std::make_unique<ap_multi>();
    h->group = std::make_unique<ap::EngineGroup>(net, max_users, e);
    h->frames.resize(static_cast<std::size_t>(max_users));
    return h.release();
  });
}

void ap_multi_destroy(ap_multi* multi) { delete multi; }

int ap_multi_num_trackers(const ap_multi* multi) {
  return multi ? multi->group->num_trackers() : 0;
}

int ap_multi_push(ap_multi* multi, int count, const int* users, const double* times_s,
                  const ap_tracker* trackers, int num_trackers) {
  if (!multi) return -1;
  try {
    const int n = multi->group->num_trackers();
    if (count < 0 || count > multi->group->max_users())
      throw ap::Error("ap_multi_push: count " + std::to_string(count) + " is not in 0.." +
                      std::to_string(multi->group->max_users()));
    if (count > 0 && (!users || !times_s || !trackers))
      throw ap::Error("ap_multi_push: users, times_s or trackers is NULL");
    if (num_trackers != n)
      throw ap::Error("ap_multi_push: the model takes " + std::to_string(n) + " trackers, got " +
                      std::to_string(num_trackers));
    for (int i = 0; i < count; ++i)
      multi->frames[static_cast<std::size_t>(i)] = Frame(times_s[i], trackers + i * n, n);
    multi->error.clear();
    return multi->group->Push(users, multi->frames.data(), count);
  } catch (const std::exception& ex) {
    multi->error = ex.what();
    return -1;
  }
}

int ap_multi_get_pose(const ap_multi* multi, int user, ap_pose* pose) {
  if (!HasUser(multi, user) || !pose) return -1;
  const ap::PoseEngine& e = multi->group->engine(user);
  if (!e.has_pose()) return -1;
  StorePose(e.pose(), pose);
  return 0;
}

void ap_multi_reset_user(ap_multi* multi, int user) {
  if (HasUser(multi, user)) multi->group->Reset(user);
}

const char* ap_multi_last_error(const ap_multi* multi) {
  return multi ? multi->error.c_str() : "no ap_multi";
}

int ap_multi_set_calibration(ap_multi* multi, int user, const ap_calibration* calibration) {
  if (!CheckUser(multi, user, "ap_multi_set_calibration")) return -1;
  return SetCalibration(multi->group->engine(user), calibration, &multi->error,
                        "ap_multi_set_calibration");
}

int ap_multi_get_calibration(const ap_multi* multi, int user, ap_calibration* calibration) {
  return CheckUser(multi, user, "ap_multi_get_calibration")
             ? GetCalibration(multi->group->engine(user), calibration)
             : -1;
}

int ap_multi_begin_tpose(ap_multi* multi, int user, double seconds) {
  if (!CheckUser(multi, user, "ap_multi_begin_tpose")) return -1;
  return BeginTPose(multi->group->engine(user), seconds, &multi->error);
}

ap_tpose_state ap_multi_tpose_state(const ap_multi* multi, int user, const char** message) {
  if (!HasUser(multi, user)) {
    if (message) *message = "no such user";
    return AP_TPOSE_NONE;
  }
  return TPoseState(multi->group->engine(user), message);
}

int ap_convert_trackers(ap_coords coords, ap_tracker* trackers, int count) {
  ap::Coords c{};
  if (!ToCoords(coords, &c) || count < 0 || (count > 0 && !trackers)) return -1;
  for (int i = 0; i < count; ++i) {
    ConvertPoint(c, trackers[i].position);
    ConvertQuat(c, trackers[i].rotation);
  }
  return 0;
}

int ap_convert_pose(ap_coords coords, ap_pose* pose) {
  ap::Coords c{};
  if (!ToCoords(coords, &c) || !pose) return -1;
  for (int j = 0; j < AP_NUM_JOINTS; ++j) {
    ConvertPoint(c, pose->position[j]);
    ConvertQuat(c, pose->local_rotation[j]);
    ConvertQuat(c, pose->global_rotation[j]);
  }
  ConvertPoint(c, pose->root_translation);
  return 0;
}

const char* ap_joint_name(int index) {
  if (index < 0 || index >= AP_NUM_JOINTS) return nullptr;
  return ap::Smpl22().names[index].c_str();
}

int ap_joint_parent(int index) {
  if (index < 0 || index >= AP_NUM_JOINTS) return -2;
  return ap::Smpl22().parents[index];
}

}  // extern "C"
