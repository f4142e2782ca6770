// Retargeting onto SMPL-22; see retarget.h for the method.
#include "offline/retarget.h"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace ap {

namespace {

// For each SMPL joint, the child whose bone direction fixes the joint's rest alignment.
constexpr int kPrimaryChild[22] = {3,  4,  5,  6,  7,  8,  9,  10, 11, 12, -1,
                                   -1, 15, 16, 17, -1, 18, 19, 20, 21, -1, -1};
// Height of SMPL's foot joint (the ball of the foot) above the floor when the sole is down:
// 4.5 cm, what the Bandai Namco toe joints show at contact after scaling to SMPL's size.
constexpr double kFootContact = 0.045;

// Joints that may be missing from a source rig.
bool Optional(int k) {
  return k == smpl::kSpine1 || k == smpl::kSpine2 || k == smpl::kSpine3 || k == smpl::kNeck ||
         k == smpl::kLeftCollar || k == smpl::kRightCollar || k == smpl::kLeftFoot ||
         k == smpl::kRightFoot;
}

JointMap MakeMap(const std::string& name, const std::array<const char*, 22>& joints) {
  JointMap m;
  m.name = name;
  for (int k = 0; k < 22; ++k) m.source[k] = joints[k];
  return m;
}

}  // namespace

std::vector<std::string> JointMap::BuiltInNames() { return {"bandai", "cmu-daz", "cmu-31"}; }

JointMap JointMap::BuiltIn(const std::string& name) {
  // Order: SMPL-22 indices (smpl22.md).
  if (name == "bandai")
    return MakeMap(name,
                   {"Hips",       "UpperLeg_L", "UpperLeg_R", "Spine", "LowerLeg_L", "LowerLeg_R",
                    "",           "Foot_L",     "Foot_R",     "Chest", "Toes_L",     "Toes_R",
                    "Neck",       "Shoulder_L", "Shoulder_R", "Head",  "UpperArm_L", "UpperArm_R",
                    "LowerArm_L", "LowerArm_R", "Hand_L",     "Hand_R"});
  if (name == "cmu-daz")
    return MakeMap(
        name, {"hip",    "lThigh", "rThigh",   "abdomen",  "lShin", "rShin",   "",        "lFoot",
               "rFoot",  "chest",  "",         "",         "neck",  "lCollar", "rCollar", "head",
               "lShldr", "rShldr", "lForeArm", "rForeArm", "lHand", "rHand"});
  if (name == "cmu-31")
    return MakeMap(
        name,
        {"Hips",        "LeftUpLeg",    "RightUpLeg",    "LowerBack", "LeftLeg",     "RightLeg",
         "Spine",       "LeftFoot",     "RightFoot",     "Spine1",    "LeftToeBase", "RightToeBase",
         "Neck",        "LeftShoulder", "RightShoulder", "Head",      "LeftArm",     "RightArm",
         "LeftForeArm", "RightForeArm", "LeftHand",      "RightHand"});
  std::string known;
  for (const auto& n : BuiltInNames()) known += (known.empty() ? "" : ", ") + n;
  throw Error("unknown joint map '" + name + "' (built in: " + known + "; or give a JSON file)");
}

JointMap JointMap::FromJsonFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open joint map file");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": not valid JSON: " + e.what());
  }
  if (!j.is_object() || !j.contains("joints") || !j["joints"].is_object())
    throw Error(path + ": a joint map needs an object \"joints\" {smpl_name: source_name}");
  JointMap m;
  m.name = j.value("name", path);
  for (const auto& [key, value] : j["joints"].items()) {
    const int k = Smpl22().Find(key);
    if (k < 0) throw Error(path + ": \"" + key + "\" is not an SMPL-22 joint name");
    if (!value.is_string()) throw Error(path + ": joint \"" + key + "\" must map to a string");
    m.source[k] = value.get<std::string>();
  }
  for (int k = 0; k < 22; ++k)
    if (m.source[k].empty() && !Optional(k))
      throw Error(path + ": required joint \"" + Smpl22().names[k] + "\" is not mapped");
  return m;
}

JointMap JointMap::Resolve(const std::string& name_or_path) {
  for (const auto& n : BuiltInNames())
    if (n == name_or_path) return BuiltIn(n);
  return FromJsonFile(name_or_path);
}

JointMap JointMap::Detect(const Skeleton& skeleton) {
  for (const auto& n : BuiltInNames()) {
    JointMap m = BuiltIn(n);
    bool ok = true;
    for (int k = 0; k < 22 && ok; ++k)
      if (!m.source[k].empty() && skeleton.Find(m.source[k]) < 0) ok = false;
    if (ok) return m;
  }
  throw Error("no built-in joint map fits this skeleton (root '" +
              (skeleton.names.empty() ? std::string() : skeleton.names[0]) +
              "'); give one with --map FILE.json");
}

namespace {

int Depth(int k) {
  int d = 0;
  for (int p = Smpl22().parents[k]; p >= 0; p = Smpl22().parents[p]) ++d;
  return d;
}

int MappedAncestor(const std::array<int, 22>& idx, int k) {
  for (int p = Smpl22().parents[k]; p >= 0; p = Smpl22().parents[p])
    if (idx[p] >= 0) return p;
  return -1;
}

int MappedDescendant(const std::array<int, 22>& idx, int k) {
  for (int c = kPrimaryChild[k]; c >= 0; c = kPrimaryChild[c])
    if (idx[c] >= 0) return c;
  return -1;
}

bool IsAncestor(const Skeleton& s, int ancestor, int j) {
  for (int p = s.parents[j]; p >= 0; p = s.parents[p])
    if (p == ancestor) return true;
  return false;
}

// Rotation about `axis` (unit) turning a's component orthogonal to the axis onto b's.
Mat3 TwistOnto(const Vec3& axis, const Vec3& a, const Vec3& b) {
  const Vec3 ap = a - a.dot(axis) * axis, bp = b - b.dot(axis) * axis;
  if (ap.norm() < 1e-9 || bp.norm() < 1e-9) return Mat3::Identity();
  const double angle = std::atan2(ap.cross(bp).dot(axis), ap.dot(bp));
  return Eigen::AngleAxisd(angle, axis).toRotationMatrix();
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const std::size_t i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

double AngleDeg(const Vec3& a, const Vec3& b) {
  return Rad2Deg(std::atan2(a.cross(b).norm(), a.dot(b)));
}

}  // namespace

RetargetResult Retarget(const Motion& src, const JointMap& map, const RetargetOptions& options) {
  const Skeleton& S = src.skeleton;
  const Skeleton& T = Smpl22();
  const std::string err = S.Validate();
  if (!err.empty()) throw Error("retarget: source skeleton: " + err);
  RetargetResult r;
  for (int k = 0; k < 22; ++k) {
    r.source_index[k] = map.source[k].empty() ? -1 : S.Find(map.source[k]);
    if (!map.source[k].empty() && r.source_index[k] < 0)
      throw Error("retarget: joint map '" + map.name + "' names source joint '" + map.source[k] +
                  "' (for " + T.names[k] + "), which the skeleton does not have");
    if (r.source_index[k] < 0 && !Optional(k))
      throw Error("retarget: joint map '" + map.name + "' leaves required joint " + T.names[k] +
                  " unmapped");
  }
  const auto& idx = r.source_index;
  for (int k = 1; k < 22; ++k) {
    const int a = MappedAncestor(idx, k);
    if (idx[k] >= 0 && !IsAncestor(S, idx[a], idx[k]))
      throw Error("retarget: source joint '" + S.names[idx[k]] + "' (" + T.names[k] +
                  ") is not below '" + S.names[idx[a]] + "' (" + T.names[a] + ")");
  }

  // Rest geometry: the source's zero pose (all joint frames identity) and SMPL's rest pose.
  const std::vector<Vec3> Z = S.RestPositions(), P = T.RestPositions();
  auto src_vec = [&](int a, int b) { return Vec3(Z[idx[b]] - Z[idx[a]]); };
  auto tgt_vec = [&](int a, int b) { return Vec3(P[b] - P[a]); };

  // The source pose matching SMPL's rest pose, built root to leaves by swinging each joint's
  // bone onto SMPL's direction; pelvis and chest also turn to put left on +X.
  std::array<Mat3, 22> rest_global;
  for (int k = 0; k < 22; ++k) {
    if (idx[k] < 0) continue;
    const int a = MappedAncestor(idx, k);
    const Mat3 parent = a < 0 ? Mat3::Identity() : rest_global[a];
    Mat3 swing = Mat3::Identity();
    const int d = MappedDescendant(idx, k);
    if (d >= 0) {
      const Vec3 v = src_vec(k, d).normalized();
      const Vec3 w = (parent.transpose() * tgt_vec(k, d)).normalized();
      swing = Quat::FromTwoVectors(v, w).toRotationMatrix();
      int left = -1, right = -1;
      if (k == smpl::kPelvis) {
        left = smpl::kLeftHip, right = smpl::kRightHip;
      } else if (k == smpl::kSpine3 || (k == smpl::kSpine2 && idx[smpl::kSpine3] < 0)) {
        left = idx[smpl::kLeftCollar] >= 0 ? smpl::kLeftCollar : smpl::kLeftShoulder;
        right = idx[smpl::kRightCollar] >= 0 ? smpl::kRightCollar : smpl::kRightShoulder;
      }
      if (left >= 0)
        swing =
            TwistOnto(w, swing * src_vec(right, left), parent.transpose() * tgt_vec(right, left)) *
            swing;
    }
    rest_global[k] = parent * swing;
    r.offset[k] = rest_global[k].transpose();
  }
  for (int k = 0; k < 22; ++k)
    if (idx[k] < 0) r.offset[k] = Mat3::Identity();

  // Body size from bone lengths (pose independent): trunk chain plus mean leg.
  auto chain_length = [&](const std::vector<int>& chain, bool source) {
    double len = 0;
    int prev = -1;
    for (int k : chain) {
      if (idx[k] < 0) continue;
      if (prev >= 0) len += (source ? src_vec(prev, k) : tgt_vec(prev, k)).norm();
      prev = k;
    }
    return len;
  };
  const std::vector<int> trunk = {0, 3, 6, 9, 12, 15}, left_leg = {1, 4, 7}, right_leg = {2, 5, 8};
  auto size = [&](bool source) {
    return chain_length(trunk, source) +
           0.5 * (chain_length(left_leg, source) + chain_length(right_leg, source));
  };
  const double src_size = size(true), tgt_size = size(false);
  if (!(src_size > 0)) throw Error("retarget: the source skeleton has zero size");
  r.unit_scale = options.unit_scale > 0 ? options.unit_scale : (src_size > 10 ? 0.01 : 1.0);
  r.height_ratio = tgt_size / (src_size * r.unit_scale);
  const double scale = r.unit_scale * r.height_ratio;

  // Global rotations: mapped joints carry the source's times the constant offset; missing
  // joints interpolate between their mapped neighbours along the chain.
  std::vector<Mat3> Gs;
  std::vector<Vec3> Ps;
  src.GlobalPose(&Gs, &Ps);
  const std::size_t F = src.num_frames, J = S.names.size();
  std::vector<Mat3> G(F * 22);
  for (std::size_t f = 0; f < F; ++f) {
    Mat3* g = &G[f * 22];
    for (int k = 0; k < 22; ++k)
      if (idx[k] >= 0) g[k] = Gs[f * J + idx[k]] * r.offset[k];
    for (int k = 0; k < 22; ++k) {
      if (idx[k] >= 0) continue;
      const int a = MappedAncestor(idx, k), d = MappedDescendant(idx, k);
      if (d < 0) {
        g[k] = g[a];
      } else {
        const double t = double(Depth(k) - Depth(a)) / double(Depth(d) - Depth(a));
        g[k] = Slerp(Quat(g[a]), Quat(g[d]), t).toRotationMatrix();
      }
    }
  }
  Motion& out = r.motion;
  out.skeleton = T;
  out.fps = src.fps;
  out.num_frames = F;
  out.rotations.resize(F * 22);
  GlobalToLocal(T, G.data(), F, out.rotations.data());
  out.translations.resize(F * 22);
  for (std::size_t f = 0; f < F; ++f) {
    for (int k = 1; k < 22; ++k) out.translations[f * 22 + k] = T.offsets[k];
    out.translations[f * 22] = scale * Ps[f * J + idx[0]];
  }

  // Floor: sources disagree on where their floor is, so it is placed from the SMPL feet: over
  // the take, the lower of the two SMPL foot joints is at its contact height (kFootContact)
  // in the frames where it is lowest (5th percentile), as it is when a sole is on the ground.
  std::vector<Vec3> pt;
  out.GlobalPose(nullptr, &pt);
  std::vector<double> low(F);
  for (std::size_t f = 0; f < F; ++f)
    low[f] = std::min(pt[f * 22 + smpl::kLeftFoot].y(), pt[f * 22 + smpl::kRightFoot].y());
  const double lift = kFootContact - Percentile(low, 0.05);
  for (std::size_t f = 0; f < F; ++f) out.translations[f * 22].y() += lift;
  return r;
}

RetargetReport EvaluateRetarget(const Motion& src, const RetargetResult& r) {
  RetargetReport rep;
  std::vector<Mat3> Gs, Gt;
  std::vector<Vec3> Ps, Pt;
  src.GlobalPose(&Gs, &Ps);
  r.motion.GlobalPose(&Gt, &Pt);
  const std::size_t F = src.num_frames, J = src.skeleton.names.size();
  const auto& idx = r.source_index;
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t f = 0; f < F; ++f) {
    for (int k = 1; k < 22; ++k) {
      const int p = Smpl22().parents[k];
      if (idx[k] < 0 || idx[p] < 0) continue;
      const Vec3 a = Pt[f * 22 + k] - Pt[f * 22 + p];
      const Vec3 b = Ps[f * J + idx[k]] - Ps[f * J + idx[p]];
      if (b.norm() < 1e-6 * (a.norm() + 1e-12)) continue;  // a zero-length source bone
      const double angle = AngleDeg(a, b);
      sum += angle;
      ++n;
      rep.max_bone_angle_deg = std::max(rep.max_bone_angle_deg, angle);
    }
    for (int k : {15, 20, 21}) {
      const Mat3 d0 = Gt[k].transpose() * Gs[idx[k]];
      const Mat3 d = Gt[f * 22 + k].transpose() * Gs[f * J + idx[k]];
      rep.max_tracker_offset_drift_deg =
          std::max(rep.max_tracker_offset_drift_deg,
                   Rad2Deg(MatrixToAxisAngle(Mat3(d0.transpose() * d)).norm()));
    }
  }
  rep.mean_bone_angle_deg = n ? sum / static_cast<double>(n) : 0;
  return rep;
}

}  // namespace ap
