// Calibration: device offsets, user size, T-pose capture, JSON config (see calibration.h).
#include "runtime/calibration.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/features.h"

namespace ap {
namespace {

// SMPL rest: midpoint of the shoulders (16, 17) relative to the head joint (15), rounded.
const Vec3 kShoulderCentreFromHead(0.0, -0.127, -0.054);

Quat Rot(int axis, double degrees) { return Quat(AxisRotation(axis, Deg2Rad(degrees))); }

// The head's rotation about +Y only (its heading).
Mat3 HeadYaw(const Quat& head) { return AxisRotation(1, HeadingAngle(head.toRotationMatrix())); }

}  // namespace

BodySize Smpl22Size() {
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const double floor = std::min(rest[smpl::kLeftFoot].y(), rest[smpl::kRightFoot].y());
  BodySize s;
  s.head_height = rest[smpl::kHead].y() - floor;
  s.wrist_span = (rest[smpl::kLeftWrist] - rest[smpl::kRightWrist]).norm();
  return s;
}

BodySize UserSizeFromStature(double stature_m, double arm_span_m) {
  if (!(stature_m > 0.5 && stature_m < 3.0))
    throw Error("calibration: a stature of " + std::to_string(stature_m) +
                " m is not plausible (0.5 .. 3 m)");
  if (arm_span_m > 0 && !(arm_span_m > 0.5 && arm_span_m < 3.5))
    throw Error("calibration: an arm span of " + std::to_string(arm_span_m) +
                " m is not plausible (0.5 .. 3.5 m)");
  const Calibration defaults;
  BodySize s;
  // Eye height minus the HMD-to-head-joint drop (the head offset's y, -0.07 m by default).
  s.head_height = 0.936 * stature_m + defaults.devices[0].offset.y();
  if (arm_span_m > 0) s.wrist_span = arm_span_m - 2.0 * 0.108 * stature_m;
  return s;
}

std::array<DeviceToJoint, 4> Calibration::DefaultDevices() {
  std::array<DeviceToJoint, 4> d;
  d[0].offset = Vec3(0.0, -0.07, -0.09);
  // Hold the controller with the forearm level and pointing forward, palm facing in, fist
  // closed. The grip frame (OpenXR /input/grip/pose: +X out of the left palm / the right hand's
  // back, i.e. to the user's right for both hands; -Z along the fingers' tube towards the thumb,
  // here up) is Rx(90deg) in OpenXR and, converted to the project frame, Rx(-90deg). SMPL's
  // wrist in that hold is the T-pose wrist turned forward (Ry(-+90deg)) and rolled thumb-up
  // (Rz(-+90deg)). rotation = device^T * wrist.
  d[1].rotation = Rot(0, 90) * Rot(2, -90) * Rot(1, -90);
  d[2].rotation = Rot(0, 90) * Rot(2, 90) * Rot(1, 90);
  // SMPL's forearm runs along +X (left) / -X (right) in the wrist frame: the wrist joint lies
  // 0.10 m from the palm centre towards the elbow.
  d[1].offset = Vec3(-0.10, 0.0, 0.0);
  d[2].offset = Vec3(0.10, 0.0, 0.0);
  return d;
}

Calibration Calibration::XrHands() {
  Calibration c;
  // The WebXR / OpenXR hand joint "wrist" (XR_HAND_JOINT_WRIST_EXT): -Z along the hand towards
  // the fingers, +Y out of the back of the hand, origin at the wrist. In a T-pose with the palms
  // down it is Ry(+90deg) (left) / Ry(-90deg) (right) in OpenXR, the same in the project frame
  // (a turn about +Y commutes with the conversion), where SMPL's wrists are the identity.
  c.devices[1] = {Rot(1, -90), Vec3::Zero()};
  c.devices[2] = {Rot(1, 90), Vec3::Zero()};
  return c;
}

Calibration Calibration::JointPoses() {
  Calibration c;
  c.devices = {};
  return c;
}

void Calibration::Validate() const {
  const auto fail = [](const std::string& what) { throw Error("calibration: " + what); };
  if (!std::isfinite(user.head_height) || !std::isfinite(user.wrist_span))
    fail("the user's size is not finite");
  if (user.head_height > 0 && !(user.head_height >= 0.3 && user.head_height <= 3.0))
    fail("a head height of " + std::to_string(user.head_height) + " m is not in [0.3, 3]");
  if (user.wrist_span > 0 && !(user.wrist_span >= 0.2 && user.wrist_span <= 3.5))
    fail("a wrist span of " + std::to_string(user.wrist_span) + " m is not in [0.2, 3.5]");
  if (!(std::abs(floor_height) <= 100)) fail("the floor height must be finite, within 100 m");
  const char* names[4] = {"head", "left", "right", "pelvis"};
  for (int i = 0; i < 4; ++i) {
    const DeviceToJoint& d = devices[static_cast<std::size_t>(i)];
    if (!d.rotation.coeffs().allFinite() || d.rotation.norm() < 1e-6)
      fail(std::string("the ") + names[i] + " device's rotation is zero or not finite");
    if (!d.offset.allFinite() || d.offset.norm() > 1)
      fail(std::string("the ") + names[i] + " device's offset is not finite or over 1 m");
  }
}

double Calibration::BodyScale() const {
  if (user.head_height <= 0) return 1.0;
  return user.head_height / Smpl22Size().head_height;
}

double Calibration::ArmFactor() const {
  if (user.wrist_span <= 0) return 1.0;
  return Smpl22Size().wrist_span * BodyScale() / user.wrist_span;
}

TrackerFrame Calibration::DevicesToJoints(const TrackerFrame& in) const {
  TrackerFrame out = in;
  for (int i = 0; i < 4; ++i) {
    TrackerSample& s = out.trackers[i];
    if (!s.valid) continue;
    s.rotation = (s.rotation.normalized() * devices[i].rotation).normalized();
    s.position = s.position + s.rotation * devices[i].offset;
  }
  return out;
}

TrackerFrame Calibration::JointsToDevices(const TrackerFrame& in) const {
  TrackerFrame out = in;
  for (int i = 0; i < 4; ++i) {
    TrackerSample& s = out.trackers[i];
    if (!s.valid) continue;
    const Quat joint = s.rotation.normalized();
    s.position = s.position - joint * devices[i].offset;
    s.rotation = (joint * devices[i].rotation.inverse()).normalized();
  }
  return out;
}

TrackerFrame Calibration::JointsToModel(const TrackerFrame& in) const {
  TrackerFrame out = in;
  const Vec3 floor(0.0, floor_height, 0.0);
  const double inv = 1.0 / BodyScale();
  for (TrackerSample& s : out.trackers) s.position = (s.position - floor) * inv;
  const double k = ArmFactor();
  if (k != 1.0 && out.trackers[0].valid) {
    const TrackerSample& head = out.trackers[0];
    const Vec3 centre = head.position + HeadYaw(head.rotation) * kShoulderCentreFromHead;
    for (int i = 1; i <= 2; ++i) {
      TrackerSample& w = out.trackers[i];
      w.position = centre + (w.position - centre) * k;
    }
  }
  return out;
}

BodyPose Calibration::ToUser(const BodyPose& model) const {
  BodyPose b = model;
  const double s = BodyScale();
  const Vec3 floor(0.0, floor_height, 0.0);
  for (Vec3& p : b.position) p = p * s + floor;
  b.root_translation = b.root_translation * s + floor;
  return b;
}

void CalibrateFromTPose(const std::vector<TrackerFrame>& device_frames, Calibration* cal) {
  Calibration offsets_only = *cal;
  offsets_only.user = BodySize{};
  double head = 0, span = 0;
  int n = 0;
  for (const TrackerFrame& f : device_frames) {
    if (!f.trackers[0].valid || !f.trackers[1].valid || !f.trackers[2].valid) continue;
    const TrackerFrame j = offsets_only.DevicesToJoints(f);
    const Vec3& h = j.trackers[0].position;
    const Vec3& l = j.trackers[1].position;
    const Vec3& r = j.trackers[2].position;
    if (!h.allFinite() || !l.allFinite() || !r.allFinite()) continue;
    head += h.y() - cal->floor_height;
    span += (l - r).norm();
    ++n;
  }
  if (n == 0) throw Error("T-pose calibration: no frame with the head and both hands tracked");
  head /= n;
  span /= n;
  if (!(head > 0.4 && head < 2.8))
    throw Error("T-pose calibration: the head joint is " + std::to_string(head) +
                " m above the floor; not plausible (is floor_height_m right?)");
  if (!(span > 0.3 * head && span < 2.0 * head))
    throw Error("T-pose calibration: the wrists are " + std::to_string(span) +
                " m apart with the head at " + std::to_string(head) +
                " m; not a T-pose (arms straight out to the sides)");
  cal->user.head_height = head;
  cal->user.wrist_span = span;
}

namespace {

// The frames of a T-pose capture with the first `trackers` devices tracked and finite.
std::vector<const TrackerFrame*> UsableTPoseFrames(const std::vector<TrackerFrame>& frames,
                                                   int trackers) {
  std::vector<const TrackerFrame*> out;
  for (const TrackerFrame& f : frames) {
    bool ok = true;
    for (int i = 0; i < trackers; ++i)
      ok = ok && f.trackers[i].valid && f.trackers[i].position.allFinite() &&
           f.trackers[i].rotation.coeffs().allFinite();
    if (ok) out.push_back(&f);
  }
  return out;
}

// Mean rotation of device i over the frames (quaternion mean, signs aligned with the first).
Quat MeanRotation(const std::vector<const TrackerFrame*>& frames, int i) {
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  for (const TrackerFrame* f : frames) {
    Eigen::Vector4d q = f->trackers[i].rotation.normalized().coeffs();
    if (q.dot(sum) < 0) q = -q;
    sum += q;
  }
  return Quat(Eigen::Vector4d(sum.normalized()));
}

// The body's yaw in a T-pose: the turn about +Y taking SMPL's rest right-to-left wrist line
// onto the user's (SMPL's is 0.13 deg off +X).
Mat3 TPoseYaw(const std::vector<const TrackerFrame*>& frames) {
  Vec3 lateral = Vec3::Zero();
  for (const TrackerFrame* f : frames) lateral += f->trackers[1].position - f->trackers[2].position;
  lateral.y() = 0;
  if (!(lateral.norm() > 0.3 * static_cast<double>(frames.size())))
    throw Error("T-pose calibration: the hands are " +
                std::to_string(lateral.norm() / static_cast<double>(frames.size())) +
                " m apart sideways; not a T-pose (arms straight out to the sides)");
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const Vec3 smpl_line = rest[smpl::kLeftWrist] - rest[smpl::kRightWrist];
  const double angle =
      std::atan2(-lateral.z(), lateral.x()) - std::atan2(-smpl_line.z(), smpl_line.x());
  return Eigen::AngleAxisd(angle, Vec3::UnitY()).toRotationMatrix();
}

}  // namespace

void CalibrateOrientationsFromTPose(const std::vector<TrackerFrame>& device_frames,
                                    Calibration* cal) {
  const auto frames = UsableTPoseFrames(device_frames, 3);
  if (frames.empty())
    throw Error("T-pose calibration: no frame with the head and both hands tracked");
  const Mat3 yaw = TPoseYaw(frames);
  for (int i = 0; i < 3; ++i)
    cal->devices[i].rotation =
        Quat(MeanRotation(frames, i).toRotationMatrix().transpose() * yaw).normalized();
}

void CalibratePelvisFromTPose(const std::vector<TrackerFrame>& device_frames, Calibration* cal) {
  const auto frames = UsableTPoseFrames(device_frames, 4);
  if (frames.empty())
    throw Error(
        "T-pose calibration: no frame with the head, both hands and the pelvis tracker tracked");
  const Mat3 yaw = TPoseYaw(frames);
  Calibration c = *cal;
  c.devices[3].rotation =
      Quat(MeanRotation(frames, 3).toRotationMatrix().transpose() * yaw).normalized();
  c.devices[3].offset = Vec3::Zero();
  // Where the pelvis joint is: below the head joint as in SMPL's rest pose, at the user's size.
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const Vec3 head_to_pelvis = c.BodyScale() * (rest[smpl::kPelvis] - rest[smpl::kHead]);
  Vec3 offset = Vec3::Zero();
  for (const TrackerFrame* f : frames) {
    const TrackerFrame joints = c.DevicesToJoints(*f);
    const Vec3 pelvis = joints.trackers[0].position + yaw * head_to_pelvis;
    offset += joints.trackers[3].rotation.conjugate() * (pelvis - f->trackers[3].position);
  }
  offset /= static_cast<double>(frames.size());
  if (!(offset.norm() < 0.5))
    throw Error("T-pose calibration: the pelvis tracker is " + std::to_string(offset.norm()) +
                " m from where the pelvis joint should be (below the head); is it worn at the "
                "hips?");
  c.devices[3].offset = offset;
  *cal = c;
}

void CalibrateFromTPoseCapture(const std::vector<TrackerFrame>& device_frames, Calibration* cal,
                               int num_trackers) {
  Calibration c = *cal;
  CalibrateOrientationsFromTPose(device_frames, &c);
  CalibrateFromTPose(device_frames, &c);
  if (num_trackers > 3) CalibratePelvisFromTPose(device_frames, &c);
  *cal = c;
}

namespace {

using nlohmann::json;

double Number(const json& j, const std::string& where, const std::string& key) {
  if (!j.is_number()) throw Error(where + ": \"" + key + "\" must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error(where + ": \"" + key + "\" is not finite");
  return v;
}

Vec3 Vector3(const json& j, const std::string& where, const std::string& key) {
  if (!j.is_array() || j.size() != 3)
    throw Error(where + ": \"" + key + "\" must be an array of 3 numbers");
  return Vec3(Number(j[0], where, key), Number(j[1], where, key), Number(j[2], where, key));
}

Quat QuaternionWxyz(const json& j, const std::string& where, const std::string& key) {
  if (!j.is_array() || j.size() != 4)
    throw Error(where + ": \"" + key + "\" must be an array of 4 numbers (w, x, y, z)");
  Quat q(Number(j[0], where, key), Number(j[1], where, key), Number(j[2], where, key),
         Number(j[3], where, key));
  if (q.norm() < 1e-6) throw Error(where + ": \"" + key + "\" is a zero quaternion");
  return q.normalized();
}

void CheckKeys(const json& obj, const std::string& where,
               std::initializer_list<const char*> known) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    if (!it.key().empty() && it.key()[0] == '_') continue;
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) throw Error(where + ": unknown key \"" + it.key() + "\"");
  }
}

}  // namespace

Calibration ParseCalibration(const std::string& text, const std::string& where) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw Error(where + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw Error(where + ": the calibration must be a JSON object");
  CheckKeys(j, where,
            {"version", "stature_m", "arm_span_m", "head_height_m", "wrist_span_m",
             "floor_height_m", "devices"});
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"] != 1)
    throw Error(where + ": \"version\" must be 1");
  Calibration c;
  // Sizes of people: positive, and within what a person measures (metres).
  auto opt = [&](const char* key) -> double {
    if (!j.contains(key) || j[key].is_null()) return 0.0;
    const double v = Number(j[key], where, key);
    if (!(v > 0 && v <= 3))
      throw Error(where + ": \"" + key + "\" must be a length in (0, 3] m (or null)");
    return v;
  };
  const double stature = opt("stature_m"), arm_span = opt("arm_span_m");
  if (stature > 0) {
    c.user = UserSizeFromStature(stature, arm_span);
  } else if (arm_span > 0) {
    throw Error(where + ": \"arm_span_m\" needs \"stature_m\" (or give \"wrist_span_m\")");
  }
  if (const double h = opt("head_height_m"); h > 0) c.user.head_height = h;
  if (const double s = opt("wrist_span_m"); s > 0) c.user.wrist_span = s;
  if (c.user.wrist_span > 0 && c.user.head_height <= 0)
    throw Error(where + ": a wrist span needs a height (\"stature_m\" or \"head_height_m\")");
  if (j.contains("floor_height_m"))
    c.floor_height = Number(j["floor_height_m"], where, "floor_height_m");
  if (std::abs(c.floor_height) > 100)
    throw Error(where + ": \"floor_height_m\" must be within 100 m of the origin");
  if (j.contains("devices")) {
    const json& d = j["devices"];
    if (!d.is_object()) throw Error(where + ": \"devices\" must be an object");
    CheckKeys(d, where + ": devices", {"head", "left", "right", "pelvis"});
    const char* names[4] = {"head", "left", "right", "pelvis"};
    for (int i = 0; i < 4; ++i) {
      if (!d.contains(names[i])) continue;
      const json& e = d[names[i]];
      const std::string w = where + ": devices." + names[i];
      if (!e.is_object()) throw Error(w + " must be an object");
      CheckKeys(e, w, {"offset_m", "rotation_wxyz"});
      if (e.contains("offset_m")) c.devices[i].offset = Vector3(e["offset_m"], w, "offset_m");
      if (c.devices[i].offset.norm() > 1)
        throw Error(w + ": \"offset_m\" is longer than 1 m: not a device on the body");
      if (e.contains("rotation_wxyz"))
        c.devices[i].rotation = QuaternionWxyz(e["rotation_wxyz"], w, "rotation_wxyz");
    }
  }
  try {
    c.Validate();
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  }
  return c;
}

Calibration LoadCalibration(const std::string& path) {
  return ParseCalibration(ReadFile(path, "calibration file"), path);
}

}  // namespace ap
