// avatarposer._avatarposer, the pybind11 module behind `import avatarposer` (docs/python.md): the
// pose engine (PoseEngine, options as the C API's), motions read as `run` reads a take and written
// by the project's writers, a take's trackers as `run` feeds them, and the metrics of `eval`, over
// numpy arrays. Bad arguments raise ValueError (FileNotFoundError for a missing file) naming the
// argument; failures inside the library raise avatarposer.Error (a RuntimeError) with its message.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/motion.h"
#include "core/skeleton.h"
#include "io/bvh.h"
#include "io/export.h"
#include "io/gltf.h"
#include "offline/evaluate.h"
#include "offline/metrics.h"
#include "offline/take_trackers.h"
#include "runtime/calibration.h"
#include "runtime/coords.h"
#include "runtime/ik.h"
#include "runtime/kernels.h"
#include "runtime/network_model.h"
#include "runtime/pose_engine.h"

namespace py = pybind11;

namespace {

constexpr int kJ = ap::smpl::kNumJoints;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

[[noreturn]] void FileNotFound(const std::string& message) {
  PyErr_SetString(PyExc_FileNotFoundError, message.c_str());
  throw py::error_already_set();
}

std::string Shape(const Array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) s += (d ? ", " : "") + std::to_string(a.shape(d));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// Throws ValueError("what must have shape (...), got (...)") unless `a` has `shape` (-1: any).
void CheckShape(const Array& a, const std::vector<py::ssize_t>& shape, const std::string& what,
                const std::string& expected) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  for (std::size_t d = 0; ok && d < shape.size(); ++d)
    ok = shape[d] < 0 || a.shape(static_cast<py::ssize_t>(d)) == shape[d];
  if (!ok) throw py::value_error(what + " must have shape " + expected + ", got " + Shape(a));
}

Array NewArray(std::vector<py::ssize_t> shape) { return Array(std::move(shape)); }

void StoreQuat(const ap::Quat& q, double* out) {
  out[0] = q.w();
  out[1] = q.x();
  out[2] = q.y();
  out[3] = q.z();
}

// --- the engine ---

// The tool's DefaultModel rule (tools/avatarposer/engine_flags.cc) from this module's place:
// models/ of the working folder, else the installed model (the module in
// PREFIX/lib/python3/dist-packages/avatarposer: PREFIX/share/avatarposer/models), else the source
// tree's.
std::string DefaultModel() {
  const std::string file = "avatarposer.safetensors";
  if (std::filesystem::exists("models/" + file)) return "models/" + file;
  const std::filesystem::path self =
      py::module_::import("avatarposer._avatarposer").attr("__file__").cast<std::string>();
  const std::filesystem::path installed =
      self.parent_path().parent_path().parent_path().parent_path().parent_path() / "share" /
      "avatarposer" / "models" / file;
  if (std::filesystem::exists(installed)) return installed.lexically_normal().string();
  return AP_DEFAULT_MODEL;
}

py::dict CalibrationToDict(const ap::Calibration& k) {
  Array rot = NewArray({4, 4}), off = NewArray({4, 3});
  for (std::size_t i = 0; i < 4; ++i) {
    StoreQuat(k.devices[i].rotation.normalized(), rot.mutable_data(static_cast<py::ssize_t>(i)));
    for (py::ssize_t a = 0; a < 3; ++a)
      off.mutable_at(static_cast<py::ssize_t>(i), a) = k.devices[i].offset[a];
  }
  py::dict d;
  d["head_height"] = std::max(0.0, k.user.head_height);
  d["wrist_span"] = std::max(0.0, k.user.wrist_span);
  d["device_rotation"] = rot;
  d["device_offset"] = off;
  return d;
}

// A calibration dict (keys of CalibrationToDict; missing ones are those of no calibration) as a
// validated ap::Calibration; ValueError prefixed by `who` for anything wrong.
ap::Calibration CalibrationFromDict(const py::dict& d, const std::string& who) {
  ap::Calibration k = ap::Calibration::JointPoses();
  for (const auto& item : d) {
    const std::string key = py::str(item.first);
    if (key == "head_height" || key == "wrist_span") {
      try {
        (key == "head_height" ? k.user.head_height : k.user.wrist_span) =
            item.second.cast<double>();
      } catch (const py::cast_error&) {
        throw py::value_error(who + ": '" + key + "' must be a number of metres");
      }
    } else if (key == "device_rotation" || key == "device_offset") {
      const bool rot = key == "device_rotation";
      const Array a = Array::ensure(item.second);
      if (!a) throw py::value_error(who + ": '" + key + "' is not an array of numbers");
      CheckShape(a, {4, rot ? 4 : 3}, who + ": '" + key + "'",
                 rot ? "(4, 4) (w, x, y, z per tracker)" : "(4, 3) (metres per tracker)");
      for (py::ssize_t i = 0; i < 4; ++i) {
        const double* r = a.data(i);
        if (rot)
          k.devices[static_cast<std::size_t>(i)].rotation = ap::Quat(r[0], r[1], r[2], r[3]);
        else
          k.devices[static_cast<std::size_t>(i)].offset = ap::Vec3(r[0], r[1], r[2]);
      }
    } else {
      throw py::value_error(who + ": unknown key '" + key +
                            "' (head_height, wrist_span, device_rotation, device_offset)");
    }
  }
  if (!(k.user.head_height >= 0) || !(k.user.wrist_span >= 0))
    throw py::value_error(who + ": head_height and wrist_span must be 0 (unknown) or positive");
  try {
    k.Validate();
  } catch (const ap::Error& e) {
    throw py::value_error(who + ": " + e.what());
  }
  return k;
}

// The model frames of a stream as arrays, `coords` applied.
struct Bodies {
  std::size_t n = 0;
  std::vector<double> time, positions, local, global, trans;
  std::vector<bool> tracking;

  void Add(const ap::BodyPose& b, ap::Coords c) {
    ++n;
    time.push_back(b.time);
    for (int j = 0; j < kJ; ++j) {
      const ap::Vec3 p = ap::ConvertPosition(c, b.position[j]);
      positions.insert(positions.end(), {p.x(), p.y(), p.z()});
      for (auto [R, out] : {std::pair{&b.local[j], &local}, std::pair{&b.global[j], &global}}) {
        double q[4];
        StoreQuat(ap::Quat(ap::ConvertRotation(c, *R)), q);
        out->insert(out->end(), q, q + 4);
      }
    }
    const ap::Vec3 t = ap::ConvertPosition(c, b.root_translation);
    trans.insert(trans.end(), {t.x(), t.y(), t.z()});
    tracking.push_back(b.tracking);
  }

  static Array ToArray(const std::vector<double>& v, std::vector<py::ssize_t> shape) {
    Array a = NewArray(std::move(shape));
    std::copy(v.begin(), v.end(), a.mutable_data());
    return a;
  }

  // One dict of arrays with a leading frame axis (batched) or of the single body.
  py::dict ToDict(bool batched) const {
    const auto s = [&](std::vector<py::ssize_t> shape) {
      if (batched) shape.insert(shape.begin(), static_cast<py::ssize_t>(n));
      return shape;
    };
    py::dict d;
    if (batched) {
      d["time"] = ToArray(time, s({}));
      py::array_t<bool> tr(static_cast<py::ssize_t>(n));
      for (std::size_t i = 0; i < n; ++i) tr.mutable_at(static_cast<py::ssize_t>(i)) = tracking[i];
      d["tracking"] = tr;
    } else {
      d["time"] = time[0];
      d["tracking"] = static_cast<bool>(tracking[0]);
    }
    d["positions"] = ToArray(positions, s({kJ, 3}));
    d["local_rotations"] = ToArray(local, s({kJ, 4}));
    d["global_rotations"] = ToArray(global, s({kJ, 4}));
    d["root_translation"] = ToArray(trans, s({3}));
    return d;
  }
};

class Engine {
 public:
  Engine(const std::optional<std::string>& weights_path, const std::string& ik, bool smoothing,
         const std::string& floor, const std::string& precision, const std::string& coords,
         double floor_y)
      : weights_(weights_path ? *weights_path : DefaultModel()) {
    ap::EngineOptions o;
    if (ik == "off") {
      o.ik = false;
    } else if (!ap::ParseIkMethod(ik, &o.ik_method)) {
      throw py::value_error("Engine: ik must be 'analytic', 'adam', 'lm' or 'off', not '" + ik +
                            "'");
    }
    o.pelvis_ik = o.ik;  // ik off: the network's pose alone, as in the C API and the tools
    if (!smoothing) o.smoothing = ap::SmoothingParams{};
    if (floor != "off" && floor != "on" && floor != "plant")
      throw py::value_error(
          "Engine: floor must be 'off', 'on' (feet kept above the floor) or "
          "'plant' (and held where they stand), not '" +
          floor + "'");
    o.floor_ik = floor != "off";
    o.foot_plant = floor == "plant";
    if (!std::isfinite(floor_y) || std::abs(floor_y) > 100)
      throw py::value_error("Engine: floor_y must be a finite height within 100 m, not " +
                            std::to_string(floor_y));
    o.floor_y = floor_y;
    ap::LoadOptions load;
    if (precision != "auto") {
      ap::kernels::Precision p{};
      if (!ap::kernels::ParsePrecision(precision, &p))
        throw py::value_error("Engine: precision must be 'auto', 'f32', 'bf16' or 'int8', not '" +
                              precision + "'");
      load.precision = p;
    }
    try {
      coords_ = ap::ParseCoords(coords);
    } catch (const ap::Error& e) {
      throw py::value_error(std::string("Engine: coords: ") + e.what());
    }
    if (!std::filesystem::is_regular_file(weights_))
      FileNotFound("Engine: weights_path '" + weights_ + "' is not a file");
    py::gil_scoped_release release;
    engine_ = ap::MakeNetworkEngine(weights_, o, load);
  }

  const std::string& weights_path() const { return weights_; }
  int num_trackers() const { return engine_->num_trackers(); }
  const char* coords() const { return ap::CoordsName(coords_); }

  int Push(double time_s, const Array& trackers) {
    CheckShape(trackers, {num_trackers(), 7}, "push: trackers", TrackerShape(false));
    const ap::TrackerFrame f = Frame(time_s, trackers.data(), "push: time_s");
    return Locked([&] { return engine_->Push(f); });
  }

  py::dict PushMany(const Array& times, const Array& trackers) {
    CheckShape(times, {-1}, "push_many: times", "(T,)");
    CheckShape(trackers, {times.shape(0), num_trackers(), 7}, "push_many: trackers",
               TrackerShape(true));
    std::vector<ap::TrackerFrame> frames;
    frames.reserve(static_cast<std::size_t>(times.shape(0)));
    for (py::ssize_t i = 0; i < times.shape(0); ++i)
      frames.push_back(
          Frame(times.at(i), trackers.data(i), "push_many: times[" + std::to_string(i) + "]"));
    Bodies out;
    Locked([&] {
      for (const ap::TrackerFrame& f : frames) {
        engine_->Push(f);
        for (const ap::BodyPose& b : engine_->produced()) out.Add(b, coords_);
      }
    });
    return out.ToDict(true);
  }

  py::object Pose() {
    std::optional<ap::BodyPose> pose = Locked([&]() -> std::optional<ap::BodyPose> {
      if (!engine_->has_pose()) return std::nullopt;
      return engine_->pose();
    });
    if (!pose) return py::none();
    Bodies b;
    b.Add(*pose, coords_);
    return b.ToDict(false);
  }

  void Reset() {
    Locked([&] { engine_->Reset(); });
  }

  void SetCalibration(const std::optional<py::dict>& calibration) {
    std::optional<ap::Calibration> k;
    if (calibration) k = CalibrationFromDict(*calibration, "set_calibration");
    Locked([&] { engine_->SetCalibration(k); });
  }

  py::object GetCalibration() {
    const std::optional<ap::Calibration> k = Locked([&] { return engine_->calibration(); });
    if (!k) return py::none();
    return CalibrationToDict(*k);
  }

  void BeginTPose(double seconds) {
    Locked([&] {
      try {
        engine_->BeginTPoseCapture(seconds);
      } catch (const ap::Error& e) {
        throw py::value_error(std::string("begin_tpose: ") + e.what());
      }
    });
  }

  py::tuple TPoseState() {
    const ap::PoseEngine::TPose t = Locked([&] { return engine_->tpose(); });
    const char* state = t.state == ap::PoseEngine::TPoseState::kCapturing ? "capturing"
                        : t.state == ap::PoseEngine::TPoseState::kDone    ? "done"
                        : t.state == ap::PoseEngine::TPoseState::kFailed  ? "failed"
                                                                          : "none";
    return py::make_tuple(state, t.message);
  }

  py::dict Stats() {
    const ap::EngineStats s = Locked([&] { return engine_->stats(); });
    py::dict d;
    d["frames_in"] = s.frames_in;
    d["model_frames"] = s.model_frames;
    d["dropped_backwards"] = s.dropped_backwards;
    d["dropped_bad_time"] = s.dropped_bad_time;
    d["invalid_samples"] = s.invalid_samples;
    d["renormalised"] = s.renormalised;
    d["resets"] = s.resets;
    return d;
  }

 private:
  std::string TrackerShape(bool batched) const {
    return std::string(batched ? "(T, " : "(") + std::to_string(num_trackers()) +
           ", 7) (px, py, pz, qw, qx, qy, qz per tracker)";
  }

  // One input frame from num_trackers() rows of 7 (a row with a NaN: that tracker is lost), in
  // the engine's frame.
  ap::TrackerFrame Frame(double time_s, const double* rows, const std::string& what) const {
    if (!std::isfinite(time_s))
      throw py::value_error(what + " must be a finite time in seconds, not " +
                            std::to_string(time_s));
    ap::TrackerFrame f;
    f.time = time_s;
    for (int i = 0; i < num_trackers(); ++i) {
      const double* r = rows + 7 * i;
      ap::TrackerSample& s = f.trackers[static_cast<std::size_t>(i)];
      s.valid = std::none_of(r, r + 7, [](double v) { return std::isnan(v); });
      if (!s.valid) continue;
      s.position = ap::ConvertPosition(coords_, ap::Vec3(r[0], r[1], r[2]));
      s.rotation = ap::ConvertRotation(coords_, ap::Quat(r[3], r[4], r[5], r[6]));
    }
    return f;
  }

  // Runs f without the GIL and with the engine to itself (one thread at a time per engine).
  template <typename F>
  auto Locked(F f) -> decltype(f()) {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    return f();
  }

  std::string weights_;
  ap::Coords coords_ = ap::Coords::kSmpl;
  std::unique_ptr<ap::PoseEngine> engine_;
  std::mutex mutex_;
};

// --- motions ---

class PyMotion {
 public:
  explicit PyMotion(ap::Motion m) : m_(std::move(m)) {}

  // An SMPL-22 motion from local rotations (w, x, y, z; [:, 0] the pelvis' global orientation)
  // and SMPL "trans" (pelvis = trans + the rest pelvis), as AppendBodyFrame builds run's output.
  PyMotion(const Array& local_rotations, const Array& root_translation, double fps) {
    CheckShape(local_rotations, {-1, kJ, 4}, "Motion: local_rotations", "(T, 22, 4) (w, x, y, z)");
    const py::ssize_t T = local_rotations.shape(0);
    CheckShape(root_translation, {T, 3}, "Motion: root_translation",
               "(T, 3) with T = " + std::to_string(T) + " as local_rotations");
    if (T == 0) throw py::value_error("Motion: local_rotations has no frames");
    if (!(fps > 0 && fps <= 1000))
      throw py::value_error("Motion: fps must be in (0, 1000], not " + std::to_string(fps));
    m_.skeleton = ap::Smpl22();
    m_.fps = fps;
    m_.num_frames = static_cast<std::size_t>(T);
    const double* q = local_rotations.data();
    const double* t = root_translation.data();
    for (py::ssize_t f = 0; f < T; ++f)
      for (int j = 0; j < kJ; ++j, q += 4) {
        const ap::Quat r(q[0], q[1], q[2], q[3]);
        if (!std::isfinite(r.norm()) || r.norm() < 1e-6)
          throw py::value_error("Motion: local_rotations[" + std::to_string(f) + ", " +
                                std::to_string(j) + "] is not a rotation (zero or not finite)");
        m_.rotations.push_back(r.normalized().toRotationMatrix());
        const ap::Vec3 trans(t[3 * f], t[3 * f + 1], t[3 * f + 2]);
        m_.translations.push_back(j == 0 ? trans + m_.skeleton.offsets[0] : m_.skeleton.offsets[j]);
      }
    try {
      ap::CheckMotion(m_, "Motion");
    } catch (const ap::Error& e) {
      throw py::value_error(e.what());
    }
  }

  const ap::Motion& motion() const { return m_; }
  double fps() const { return m_.fps; }
  std::size_t num_frames() const { return m_.num_frames; }
  py::ssize_t J() const { return m_.num_joints(); }
  py::ssize_t T() const { return static_cast<py::ssize_t>(m_.num_frames); }

  Array Positions() const {
    std::vector<ap::Vec3> p;
    m_.GlobalPose(nullptr, &p);
    Array a = NewArray({T(), J(), 3});
    double* out = a.mutable_data();
    for (const ap::Vec3& v : p) out = std::copy(v.data(), v.data() + 3, out);
    return a;
  }
  Array LocalRotations() const {
    Array a = NewArray({T(), J(), 4});
    double* out = a.mutable_data();
    for (const ap::Mat3& R : m_.rotations) {
      StoreQuat(ap::Quat(R), out);
      out += 4;
    }
    return a;
  }
  Array RootTranslation() const {
    Array a = NewArray({T(), 3});
    for (py::ssize_t f = 0; f < T(); ++f) {
      const ap::Vec3 t =
          m_.translations[static_cast<std::size_t>(f * J())] - m_.skeleton.offsets[0];
      std::copy(t.data(), t.data() + 3, a.mutable_data(f));
    }
    return a;
  }

 private:
  ap::Motion m_;
};

PyMotion LoadMotion(const std::string& path, const std::string& map, double fps_override) {
  const std::string ext = ap::FileExtension(path);
  if (ext != ".bvh" && ext != ".npz")
    throw py::value_error("load_motion: path must be a .bvh or an AMASS .npz, not '" + path + "'");
  if (!(fps_override >= 0 && fps_override <= 1000))
    throw py::value_error(
        "load_motion: fps_override must be 0 (the file's rate) or in (0, 1000], "
        "not " +
        std::to_string(fps_override));
  if (ext == ".npz" && map != "auto")
    throw py::value_error("load_motion: map is for BVH takes; '" + path + "' is an AMASS .npz");
  if (!std::filesystem::exists(path)) FileNotFound("load_motion: '" + path + "' does not exist");
  py::gil_scoped_release release;
  if (ext == ".bvh" && map != "none")  // as `run` reads a take: retargeted to SMPL-22
    return PyMotion(ap::TrackersFromBvh(path, map, fps_override).body);
  ap::Motion m = ap::ReadMotionFile(path, fps_override);
  if (!ap::IsSmpl22Skeleton(m.skeleton))
    throw py::value_error("load_motion: map='none' reads a BVH of SMPL-22's joints as it is; '" +
                          path + "' has " + std::to_string(m.num_joints()) +
                          " other joints: use map='auto'");
  return PyMotion(std::move(m));
}

void SaveMotion(const PyMotion& motion, const std::string& path) {
  const std::string ext = ap::FileExtension(path);
  if (ext != ".bvh" && ext != ".npz" && ext != ".glb" && ext != ".gltf")
    throw py::value_error("save_motion: path must end in .bvh, .npz, .glb or .gltf, not '" + path +
                          "'");
  py::gil_scoped_release release;
  if (ext == ".bvh")
    ap::WriteBvh(path, motion.motion());
  else if (ext == ".npz")
    ap::WriteAmassNpz(path, motion.motion());
  else
    ap::WriteGltf(path, motion.motion());
}

py::tuple TakeTrackers(const PyMotion& motion, int num_trackers) {
  if (num_trackers != 3 && num_trackers != 4)
    throw py::value_error(
        "take_trackers: num_trackers must be 3 (head, wrists) or 4 (and the "
        "pelvis), not " +
        std::to_string(num_trackers));
  ap::TrackingData d;
  {
    py::gil_scoped_release release;
    d = ap::TrackersFromMotion(motion.motion(), num_trackers);
  }
  const auto T = static_cast<py::ssize_t>(d.frames.size());
  Array times = NewArray({T}), trackers = NewArray({T, num_trackers, 7});
  double* out = trackers.mutable_data();
  for (py::ssize_t f = 0; f < T; ++f) {
    const ap::TrackerFrame& fr = d.frames[static_cast<std::size_t>(f)];
    times.mutable_at(f) = fr.time;
    for (int i = 0; i < num_trackers; ++i, out += 7) {
      const ap::TrackerSample& s = fr.trackers[static_cast<std::size_t>(i)];
      std::copy(s.position.data(), s.position.data() + 3, out);
      StoreQuat(s.rotation, out + 3);
    }
  }
  return py::make_tuple(times, trackers);
}

// `eval`'s JSON of one sequence (EvalToJson: the same keys and numbers), without the keys that
// describe an engine pass (ik, smoothing, us_per_frame).
py::object Evaluate(const PyMotion& prediction, const PyMotion& ground_truth) {
  std::string text;
  {
    py::gil_scoped_release release;
    ap::EvalResult r;
    try {
      r.sequences = {ap::CompareMotions("evaluate", prediction.motion(), ground_truth.motion())};
    } catch (const ap::Error& e) {
      throw py::value_error(e.what());
    }
    r.mean = ap::AverageMetrics(r.sequences);
    nlohmann::json j = ap::EvalToJson(r, false);
    for (const char* key : {"ik", "smoothing", "us_per_frame"}) j.erase(key);
    text = j.dump();
  }
  return py::module_::import("json").attr("loads")(text);
}

}  // namespace

PYBIND11_MODULE(_avatarposer, m) {
  m.doc() =
      "AvatarPoser in C++: a full body (SMPL-22) from a VR headset and two controllers.\n\n"
      "Engine runs the real-time pipeline; load_motion / save_motion read and write takes;\n"
      "take_trackers gives a take's tracker input and evaluate the protocol's metrics.\n"
      "Coordinates: metres, right-handed, +Y up; quaternions (w, x, y, z). docs/python.md.";
  py::register_exception<ap::Error>(m, "Error", PyExc_RuntimeError);
  m.attr("Error").attr("__doc__") =
      "A failure inside the library (a malformed file, a model that cannot be loaded); a "
      "RuntimeError carrying the library's message.";

  m.attr("JOINT_NAMES") = ap::Smpl22().names;
  m.attr("PARENTS") = ap::Smpl22().parents;
  m.attr("NUM_JOINTS") = kJ;

  m.def("default_model", &DefaultModel,
        "The weights file Engine() loads without weights_path: models/avatarposer.safetensors "
        "of the working folder, else the installed one "
        "(PREFIX/share/avatarposer/models), else the source tree's.");

  py::class_<Engine>(m, "Engine",
                     "The real-time pose engine: tracker poses at any rate in, SMPL-22 bodies at "
                     "the model's 60 Hz out.\n\n"
                     "Trackers, in order: head, left wrist, right wrist (then pelvis for a "
                     "four-input model), each a row (px, py, pz, qw, qx, qy, qz); a row with a "
                     "NaN is a lost tracker (its last pose is held). Without a calibration they "
                     "are those joints' poses; with one (set_calibration, begin_tpose) the "
                     "devices'. One thread at a time uses an engine (calls are serialised); long "
                     "calls release the GIL.")
      .def(py::init<const std::optional<std::string>&, const std::string&, bool, const std::string&,
                    const std::string&, const std::string&, double>(),
           py::arg("weights_path") = py::none(), py::arg("ik") = "analytic",
           py::arg("smoothing") = true, py::arg("floor") = "off", py::arg("precision") = "auto",
           py::arg("coords") = "smpl", py::arg("floor_y") = 0.0,
           "Loads a weights file (None: default_model()).\n\n"
           "ik: 'analytic', 'adam', 'lm' or 'off' (the network's pose alone).\n"
           "smoothing: the weights file's own output filter (True) or none.\n"
           "floor: 'off', 'on' (feet kept at or above y = floor_y) or 'plant' (and held where\n"
           "they stand). precision: 'auto', 'f32', 'bf16' or 'int8'.\n"
           "coords: the trackers' and bodies' convention: 'smpl' (+Z forward), 'openxr'\n"
           "(-Z forward) or 'unity' (left-handed).\n"
           "floor_y: the floor's height in the input frame, metres (0 in an OpenXR STAGE).")
      .def_property_readonly("num_trackers", &Engine::num_trackers,
                             "Trackers the model takes (3, or 4 with the pelvis).")
      .def_property_readonly("weights_path", &Engine::weights_path, "The weights file loaded.")
      .def_property_readonly("coords", &Engine::coords, "The coordinate convention in use.")
      .def("push", &Engine::Push, py::arg("time_s"), py::arg("trackers"),
           "Pushes one frame: trackers of shape (num_trackers, 7) at time_s (seconds,\n"
           "increasing). Returns the model frames it made (0 when none is due yet, or the time\n"
           "did not increase); pose() is the latest.")
      .def("push_many", &Engine::PushMany, py::arg("times"), py::arg("trackers"),
           "Pushes T frames at once (times (T,), trackers (T, num_trackers, 7)), without the\n"
           "GIL. Returns every body made, as a dict of arrays with a leading axis N: time (N,),\n"
           "positions (N, 22, 3), local_rotations and global_rotations (N, 22, 4),\n"
           "root_translation (N, 3), tracking (N,).")
      .def("pose", &Engine::Pose,
           "The latest body, or None before the first: a dict with time, positions (22, 3),\n"
           "local_rotations (22, 4) ([0] the pelvis' global orientation), global_rotations\n"
           "(22, 4), root_translation (3,) (SMPL trans: pelvis = trans + rest pelvis) and\n"
           "tracking (False while a tracker is held or easing back).")
      .def("reset", &Engine::Reset, "Starts a new stream (the next frames use growing windows).")
      .def("set_calibration", &Engine::SetCalibration, py::arg("calibration"),
           "Uses a calibration dict from now on (None: none, the trackers are the joints) and\n"
           "restarts the stream. Keys: head_height, wrist_span (m, 0: unknown),\n"
           "device_rotation (4, 4), device_offset (4, 3); missing keys are those of none.")
      .def("get_calibration", &Engine::GetCalibration,
           "The calibration in use as a dict (a T-pose capture's result included), or None.")
      .def("begin_tpose", &Engine::BeginTPose, py::arg("seconds"),
           "Starts a T-pose capture: the frames pushed over the next `seconds` (in (0, 60]) are\n"
           "taken while the user stands arms out, palms down, and make no bodies; then the\n"
           "device rotations and the user's size are measured and the stream restarts.")
      .def("tpose_state", &Engine::TPoseState,
           "The T-pose capture's (state, message): state 'none', 'capturing', 'done' or\n"
           "'failed'; the message says what was measured or why it failed.")
      .def("stats", &Engine::Stats,
           "Input counts: frames_in, model_frames, dropped_backwards, dropped_bad_time,\n"
           "invalid_samples, renormalised, resets.");

  m.def(
      "calibration_xr_devices", [] { return CalibrationToDict(ap::Calibration{}); },
      "The estimated offsets of an OpenXR headset (view pose) and controller grips "
      "(/input/grip/pose); size unknown.");
  m.def(
      "calibration_xr_hands", [] { return CalibrationToDict(ap::Calibration::XrHands()); },
      "The same head, with tracked hands (the OpenXR / WebXR hand joint 'wrist' poses) "
      "instead of controllers; size unknown.");
  m.def(
      "calibration_set_stature",
      [](const py::dict& cal, double stature_m, double arm_span_m) {
        ap::Calibration k = CalibrationFromDict(cal, "calibration_set_stature");
        if (!(arm_span_m >= 0))
          throw py::value_error(
              "calibration_set_stature: arm_span_m must be 0 (unknown) or a "
              "span in metres, not " +
              std::to_string(arm_span_m));
        try {
          k.user = ap::UserSizeFromStature(stature_m, arm_span_m);
        } catch (const ap::Error& e) {
          throw py::value_error(std::string("calibration_set_stature: ") + e.what());
        }
        return CalibrationToDict(k);
      },
      py::arg("calibration"), py::arg("stature_m"), py::arg("arm_span_m") = 0.0,
      "A copy of the calibration with the user's size from a standing height and a "
      "fingertip-to-fingertip arm span (0: unknown), metres.");

  py::class_<PyMotion>(m, "Motion",
                       "An SMPL-22 motion (a take): fps, and per frame the joints' local "
                       "rotations and the root translation; positions come from forward "
                       "kinematics. Immutable.")
      .def(py::init<const Array&, const Array&, double>(), py::arg("local_rotations"),
           py::arg("root_translation"), py::arg("fps"),
           "An SMPL-22 motion from local_rotations (T, 22, 4) (w, x, y, z; [:, 0] the pelvis'\n"
           "global orientation) and root_translation (T, 3) (SMPL trans), at fps; e.g. the\n"
           "bodies of Engine.push_many at 60.")
      .def_property_readonly("fps", &PyMotion::fps, "Frames per second.")
      .def_property_readonly("num_frames", &PyMotion::num_frames, "Frames (T).")
      .def("__len__", &PyMotion::num_frames)
      .def_property_readonly("positions", &PyMotion::Positions,
                             "Joint world positions (T, 22, 3), metres.")
      .def_property_readonly("local_rotations", &PyMotion::LocalRotations,
                             "Local rotations (T, 22, 4), w, x, y, z; [:, 0] is the pelvis' "
                             "global orientation.")
      .def_property_readonly("root_translation", &PyMotion::RootTranslation,
                             "SMPL trans (T, 3): pelvis = trans + the rest pelvis.")
      .def_property_readonly(
          "joint_names", [](const PyMotion& p) { return p.motion().skeleton.names; },
          "The 22 joint names (JOINT_NAMES).")
      .def_property_readonly(
          "parents", [](const PyMotion& p) { return p.motion().skeleton.parents; },
          "Each joint's parent index (-1 for the pelvis).")
      .def(
          "resample",
          [](const PyMotion& p, double fps) {
            if (!(fps > 0 && fps <= 1000))
              throw py::value_error("resample: fps must be in (0, 1000], not " +
                                    std::to_string(fps));
            return PyMotion(ap::Resample(p.motion(), fps));
          },
          py::arg("fps"),
          "The motion at another rate (slerped rotations, interpolated translations), as "
          "`run` resamples a take's body to compare it with the 60 Hz prediction.")
      .def("__repr__", [](const PyMotion& p) {
        return "<avatarposer.Motion " + std::to_string(p.num_frames()) + " frames at " +
               py::str(py::float_(p.fps())).cast<std::string>() + " Hz>";
      });

  m.def("load_motion", &LoadMotion, py::arg("path"), py::arg("map") = "auto",
        py::arg("fps_override") = 0.0,
        "Reads a take as an SMPL-22 Motion: a BVH of any rig retargeted as `avatarposer run`\n"
        "does (map: 'auto', 'bandai', 'cmu-daz', 'cmu-31', 'smpl' or a JSON map file; 'none'\n"
        "reads a BVH of SMPL-22 joints, e.g. one save_motion wrote, as it is), or an AMASS\n"
        ".npz. fps_override > 0 replaces a BVH's rate (an .npz keeps every\n"
        "round(rate / fps_override)-th frame).");
  m.def("save_motion", &SaveMotion, py::arg("motion"), py::arg("path"),
        "Writes a Motion by the path's extension: .bvh, .npz (AMASS parameters), .glb or\n"
        ".gltf (a skinned armature), atomically.");
  m.def("take_trackers", &TakeTrackers, py::arg("motion"), py::arg("num_trackers") = 3,
        "The joint poses `avatarposer run` feeds the engine for a take: (times (T,),\n"
        "trackers (T, num_trackers, 7)), the head, wrists (and pelvis) at frame f / fps.");
  m.def("evaluate", &Evaluate, py::arg("prediction"), py::arg("ground_truth"),
        "The protocol's metrics of a prediction against a ground truth Motion (same rate; the\n"
        "frames both have), as `avatarposer eval`'s JSON: mpjpe_cm, mpjre_deg, mpjve_cms,\n"
        "jitter, jitter_gt, hpe_cm, upe_cm, lpe_cm, rootpe_cm, foot_skate_cms, ..., n_frames,\n"
        "per_joint_mpjpe_cm and joints.");
}
