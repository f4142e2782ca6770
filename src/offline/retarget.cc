// Retargeting onto SMPL-22; see retarget.h for the method.
#include "offline/retarget.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"

namespace ap {

namespace {

// For each SMPL joint, the child whose bone direction fixes the joint's rest alignment.
constexpr int kPrimaryChild[22] = {3,  4,  5,  6,  7,  8,  9,  10, 11, 12, -1,
                                   -1, 15, 16, 17, -1, 18, 19, 20, 21, -1, -1};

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

std::vector<std::string> JointMap::BuiltInNames() {
  return {"bandai", "cmu-daz", "cmu-31", "smpl"};
}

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
  if (name == "smpl") {
    JointMap m;
    m.name = name;
    for (int k = 0; k < 22; ++k) m.source[k] = Smpl22().names[k];
    return m;
  }
  std::string known;
  for (const auto& n : BuiltInNames()) known += (known.empty() ? "" : ", ") + n;
  throw Error("unknown joint map '" + name + "' (built in: " + known + "; or give a JSON file)");
}

JointMap JointMap::FromJsonFile(const std::string& path) {
  return FromJson(ReadFile(path, "joint map file"), path);
}

JointMap JointMap::FromJson(const std::string& text, const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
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

bool IsTrunk(int k) {
  return k == smpl::kPelvis || k == smpl::kSpine1 || k == smpl::kSpine2 || k == smpl::kSpine3;
}

double AngleDeg(const Vec3& a, const Vec3& b) {
  return Rad2Deg(std::atan2(a.cross(b).norm(), a.dot(b)));
}

// Wahba's problem: the rotation C minimising sum w |C a - b|^2 over direction pairs (a in SMPL's
// joint frame, b in the source joint's frame), from H = sum w a b^T (Kabsch, by SVD).
Mat3 SolveWahba(const Mat3& H) {
  Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3 U = svd.matrixU(), V = svd.matrixV();
  Mat3 D = Mat3::Identity();
  D(2, 2) = (V * U.transpose()).determinant() < 0 ? -1.0 : 1.0;
  return V * D * U.transpose();
}

// Weight of the reference frame's axes (the "mean pose is SMPL's rest" rule, which decides only
// what the geometry leaves free: it is 1% of a bone direction's weight).
constexpr double kReferenceWeight = 0.01;

// Direction pairs of one joint, gathered over the take: each observed world direction is taken
// into the source joint's frame, so the fit is a constant rotation of that frame.
struct FrameFit {
  Mat3 H = Mat3::Zero();
  Vec3 primary_target = Vec3::Zero();  // SMPL-frame bone direction that must come out exact
  Vec3 primary_sum = Vec3::Zero();     // its observations in the source frame, summed
  // How firmly the geometry holds each rotation axis (SMPL joint frame): sum w (I - a a^T), the
  // curvature of the fit's cost; and the same of the rule's terms, which is a multiple of I.
  Mat3 geometry_hold = Mat3::Zero();
  double rule_hold = 0;
  void Add(const Vec3& target, const Vec3& observed_local, double weight) {
    const double n = observed_local.norm();
    if (!(n > 1e-12) || !(weight > 0)) return;  // a zero-length bone has no direction
    const Vec3 a = target.normalized();
    H += weight * a * (observed_local / n).transpose();
    geometry_hold += weight * (Mat3::Identity() - a * a.transpose());
  }
  void AddPrimary(const Vec3& target, const Vec3& observed_local) {
    const double n = observed_local.norm();
    if (!(n > 1e-12)) return;
    primary_target = target.normalized();
    primary_sum += observed_local / n;
    Add(target, observed_local, 1.0);
  }
  // The rule: the reference joint's frame R (seen in the source joint's frame) is SMPL's rest.
  void AddReference(const Mat3& R) {
    for (int i = 0; i < 3; ++i) H += kReferenceWeight * Vec3::Unit(i) * R.col(i).transpose();
    rule_hold += 2 * kReferenceWeight;  // sum over the axes of (I - e e^T) = 2 I
  }
  // The fitted rotation, turned so the primary bone's mean direction matches exactly.
  Mat3 Solve() const {
    Mat3 C = SolveWahba(H);
    if (primary_sum.norm() > 1e-9)
      C = Quat::FromTwoVectors(C * primary_target, primary_sum.normalized()).toRotationMatrix() * C;
    return C;
  }
};

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The limb whose hinge (knee or elbow) fixes a joint's twist: {upper, middle, lower} SMPL joints
// and the hinge axis in SMPL's frames (knees flex about +X; elbows about -Y on the left, +Y on
// the right), or middle = -1.
struct Hinge {
  int upper, middle, lower;
  Vec3 axis;
};
Hinge HingeOf(int k) {
  switch (k) {
    case smpl::kLeftHip:
    case smpl::kLeftKnee:
      return {smpl::kLeftHip, smpl::kLeftKnee, smpl::kLeftAnkle, Vec3::UnitX()};
    case smpl::kRightHip:
    case smpl::kRightKnee:
      return {smpl::kRightHip, smpl::kRightKnee, smpl::kRightAnkle, Vec3::UnitX()};
    case smpl::kLeftShoulder:
    case smpl::kLeftElbow:
      return {smpl::kLeftShoulder, smpl::kLeftElbow, smpl::kLeftWrist, -Vec3::UnitY()};
    case smpl::kRightShoulder:
    case smpl::kRightElbow:
      return {smpl::kRightShoulder, smpl::kRightElbow, smpl::kRightWrist, Vec3::UnitY()};
    default:
      return {-1, -1, -1, Vec3::Zero()};
  }
}

// World hinge axis of a limb in one frame (upper bone x lower bone) and its weight, the squared
// sine of the bend (a straight limb says nothing about its hinge).
std::pair<Vec3, double> HingeAxis(const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 u = b - a, l = c - b;
  const double nu = u.norm(), nl = l.norm();
  if (!(nu > 1e-12) || !(nl > 1e-12)) return {Vec3::Zero(), 0.0};
  const Vec3 n = u.cross(l) / (nu * nl);
  return {n, n.squaredNorm()};
}

// The rule's share of the decision on a rotation axis above which the axis is reported as left
// to the rule (UndeterminedRotation): the geometry holds it less than three times as firmly.
constexpr double kNoteRuleShare = 0.25;

// Appends what the geometry gathered in `fit` leaves to the rule for SMPL joint k: the rotation
// axes on which the rule's share of the decision, rule / (rule + geometry), is kNoteRuleShare or
// more.
void NoteUndetermined(int k, const FrameFit& fit, std::vector<UndeterminedRotation>* out) {
  if (!(fit.rule_hold > 0)) return;  // no reference joint: nothing was left to the rule
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(fit.geometry_hold);  // ascending
  auto share = [&](int i) {
    return fit.rule_hold / (fit.rule_hold + std::max(eig.eigenvalues()[i], 0.0));
  };
  UndeterminedRotation u;
  u.joint = k;
  u.free_axes = 0;
  for (int i = 0; i < 3; ++i) u.free_axes += share(i) >= kNoteRuleShare ? 1 : 0;
  if (u.free_axes == 0) return;
  u.rule_share = share(0);
  const std::vector<std::string>& names = Smpl22().names;
  u.what = names[static_cast<std::size_t>(k)];
  if (u.free_axes == 1) {
    u.axis = eig.eigenvectors().col(0);
    u.twist = fit.primary_sum.norm() > 0 &&
              std::abs(u.axis.dot(fit.primary_target)) > 0.866;  // within 30 deg of the bone
    const Hinge h = HingeOf(k);
    char buf[160];
    if (u.twist && h.middle >= 0) {
      // The hold on the twist, per frame, is the mean squared sine of the bend.
      const double per_frame = eig.eigenvalues()[0] * 2 * kReferenceWeight / fit.rule_hold;
      std::snprintf(buf, sizeof buf,
                    ": twist about its bone, for the %s hardly bends (like a steady %.1f deg bend)",
                    names[static_cast<std::size_t>(h.middle)].c_str(),
                    Rad2Deg(std::asin(std::sqrt(std::clamp(per_frame, 0.0, 1.0)))));
    } else if (u.twist) {
      std::snprintf(buf, sizeof buf, ": twist about its bone (nothing in the rig shows its roll)");
    } else {
      int i;
      const double along = u.axis.cwiseAbs().maxCoeff(&i);
      if (along > 0.95)  // head with eyes: the pitch about X (left-right), which needs the face
        std::snprintf(buf, sizeof buf, ": rotation about its %c axis", "XYZ"[i]);
      else
        std::snprintf(buf, sizeof buf, ": rotation about (%.2f, %.2f, %.2f) in its frame",
                      u.axis.x(), u.axis.y(), u.axis.z());
    }
    u.what += buf;
  } else if (u.free_axes == 3) {
    u.what += ": its whole frame (no mapped joint beyond it, such as toes, fingers or eyes)";
  } else {
    u.what += ": two of its frame's three axes";
  }
  u.what += ", " + std::to_string(static_cast<int>(std::lround(100 * u.rule_share))) +
            "% from the take's mean pose";
  out->push_back(std::move(u));
}

// The constant rotations C_k (G_smpl = G_src C_k) that give each SMPL joint SMPL's own frame,
// root to leaves, from the take's geometry:
// - the bone to the joint's mapped child points along SMPL's rest bone (exactly, on average);
//   for the trunk, the line to the head (from the chest, for the neck);
// - pelvis: the hips' left-right line; chest: the collars' (or shoulders');
// - hips and knees: the knee's hinge is +X; shoulders and elbows: the elbow's is -Y / +Y;
// - wrists: the source hand's children (the fingers along +-X, the thumb towards +Z: palms
//   down); head: a left/right pair of eye joints along +X;
// - what stays free (the twist of spine, neck and collars, the head's pitch, feet, and wrists
//   without fingers): the mean rotation relative to the reference joint (the parent; the chest
//   for the head) is SMPL's rest, identity.
// One take's world pose, as the fit reads it.
struct TakePose {
  std::size_t frames = 0;
  std::vector<Mat3> G;
  std::vector<Vec3> P;
};

// The source joint of each SMPL joint, checked against the map and the skeleton's tree.
std::array<int, 22> SourceIndex(const Skeleton& S, const JointMap& map) {
  const Skeleton& T = Smpl22();
  std::array<int, 22> idx;
  for (int k = 0; k < 22; ++k) {
    idx[k] = map.source[k].empty() ? -1 : S.Find(map.source[k]);
    if (!map.source[k].empty() && idx[k] < 0)
      throw Error("retarget: joint map '" + map.name + "' names source joint '" + map.source[k] +
                  "' (for " + T.names[k] + "), which the skeleton does not have");
    if (idx[k] < 0 && !Optional(k))
      throw Error("retarget: joint map '" + map.name + "' leaves required joint " + T.names[k] +
                  " unmapped");
  }
  for (int k = 1; k < 22; ++k) {
    const int a = MappedAncestor(idx, k);
    if (idx[k] >= 0 && !IsAncestor(S, idx[a], idx[k]))
      throw Error("retarget: source joint '" + S.names[idx[k]] + "' (" + T.names[k] +
                  ") is not below '" + S.names[idx[a]] + "' (" + T.names[a] + ")");
  }
  return idx;
}

// MeasureSmplRest, from the source joint of each SMPL joint.
SmplRestDeviation RestDeviation(const Skeleton& S, const std::array<int, 22>& idx) {
  const std::vector<Vec3> P = Smpl22().RestPositions(), Q = S.RestPositions();
  auto at = [&](int k) { return Q[static_cast<std::size_t>(idx[k])]; };
  const double body = (at(smpl::kHead) - at(smpl::kPelvis)).norm();
  SmplRestDeviation worst;
  for (int k = 1; k < 22; ++k) {
    if (idx[k] < 0) {
      if (worst.unmapped < 0) worst.unmapped = k;
      continue;
    }
    const int a = MappedAncestor(idx, k);
    const Vec3 bone = at(k) - at(a);
    const double deg = bone.norm() > 0.005 * body ? AngleDeg(bone, P[k] - P[a]) : 180.0;
    if (deg > worst.deg) worst.deg = deg, worst.joint = k;
  }
  return worst;
}

bool IsSmplRest(const SmplRestDeviation& d) {
  return d.unmapped < 0 && d.deg <= kSmplRestToleranceDeg;
}

// `undetermined`, where not null, gets what the geometry left to the rule (NoteUndetermined).
std::array<Mat3, 22> CanonicalOffsets(const Skeleton& S, const std::array<int, 22>& idx,
                                      const std::vector<TakePose>& takes,
                                      std::vector<UndeterminedRotation>* undetermined) {
  const std::vector<Vec3> P = Smpl22().RestPositions();
  const std::size_t J = S.names.size();
  std::vector<std::vector<int>> children(J);
  for (std::size_t j = 1; j < J; ++j)
    children[static_cast<std::size_t>(S.parents[j])].push_back(int(j));
  std::array<Mat3, 22> C;
  for (int k = 0; k < 22; ++k) C[k] = Mat3::Identity();
  const int chest = idx[smpl::kSpine3] >= 0 ? smpl::kSpine3 : smpl::kSpine2;
  // Whether two mapped SMPL joints' source joints are apart in the first frame, by more than
  // 0.5% of the pelvis-head distance (a shorter bone has no reliable direction).
  const std::vector<Vec3>& P0 = takes[0].P;
  const double body = (P0[static_cast<std::size_t>(idx[smpl::kHead])] -
                       P0[static_cast<std::size_t>(idx[smpl::kPelvis])])
                          .norm();
  auto Apart = [&](int a, int b) {
    return (P0[static_cast<std::size_t>(idx[a])] - P0[static_cast<std::size_t>(idx[b])]).norm() >
           0.005 * body;
  };
  for (int k = 0; k < 22; ++k) {
    const int s = idx[k];
    if (s < 0) continue;
    // The first mapped joint down the chain that is apart from this one (some rigs put two
    // joints at one place: CMU-31's Hips and LowerBack, Spine1 and Neck, both collars).
    int d = MappedDescendant(idx, k);
    while (d >= 0 && !Apart(k, d)) d = MappedDescendant(idx, d);
    // The trunk and the neck take the long line to the head instead (from the chest, for the
    // neck): rigs place their spine joints differently, and a straight rig's short spine bones
    // swung onto SMPL's curved rest spine would zig-zag by 20-40 deg when the body stands up.
    int from = k;
    if (IsTrunk(k)) d = smpl::kHead;
    if (k == smpl::kNeck) from = chest, d = smpl::kHead;
    int lat_l = -1, lat_r = -1;
    if (k == smpl::kPelvis) lat_l = smpl::kLeftHip, lat_r = smpl::kRightHip;
    if (k == chest) {
      const bool collars = idx[smpl::kLeftCollar] >= 0 && idx[smpl::kRightCollar] >= 0 &&
                           Apart(smpl::kLeftCollar, smpl::kRightCollar);
      lat_l = collars ? smpl::kLeftCollar : smpl::kLeftShoulder;
      lat_r = collars ? smpl::kRightCollar : smpl::kRightShoulder;
    }
    const Hinge hinge = HingeOf(k);
    const int ref = k == smpl::kHead && idx[chest] >= 0 ? chest : MappedAncestor(idx, k);
    // Source children of wrists (fingers, thumb) and head (eyes).
    std::vector<int> fingers, thumbs, eye_l, eye_r;
    const bool wrist = k == smpl::kLeftWrist || k == smpl::kRightWrist;
    for (int c : children[static_cast<std::size_t>(s)]) {
      const std::string n = Lower(S.names[static_cast<std::size_t>(c)]);
      if (wrist) (n.find("thumb") != std::string::npos ? thumbs : fingers).push_back(c);
      if (k == smpl::kHead && n.find("eye") != std::string::npos) {
        if (n.rfind("left", 0) == 0 || n[0] == 'l') eye_l.push_back(c);
        if (n.rfind("right", 0) == 0 || n[0] == 'r') eye_r.push_back(c);
      }
    }
    const double side = k == smpl::kLeftWrist ? 1.0 : -1.0;
    FrameFit fit;
    for (const TakePose& take : takes)
      for (std::size_t f = 0; f < take.frames; ++f) {
        const std::vector<Mat3>& Gs = take.G;
        const Mat3 Gt = Gs[f * J + static_cast<std::size_t>(s)].transpose();
        auto pos = [&](int j) { return take.P[f * J + static_cast<std::size_t>(j)]; };
        auto smpl_pos = [&](int j) { return pos(idx[j]); };
        if (d >= 0) fit.AddPrimary(P[d] - P[from], Gt * (smpl_pos(d) - smpl_pos(from)));
        if (lat_l >= 0 && idx[lat_l] >= 0 && idx[lat_r] >= 0)
          fit.Add(P[lat_l] - P[lat_r], Gt * (smpl_pos(lat_l) - smpl_pos(lat_r)), 1.0);
        if (hinge.middle >= 0) {
          const auto [axis, w] =
              HingeAxis(smpl_pos(hinge.upper), smpl_pos(hinge.middle), smpl_pos(hinge.lower));
          fit.Add(hinge.axis, Gt * axis, w);
        }
        if (wrist && !fingers.empty()) {
          Vec3 hand = Vec3::Zero();
          for (int c : fingers) hand += pos(c) - pos(s);
          fit.AddPrimary(side * Vec3::UnitX(), Gt * hand);
          for (int t : thumbs)
            fit.Add(-side * Vec3::UnitY(), Gt * hand.cross(pos(t) - pos(s)), 1.0);
        }
        if (eye_l.size() == 1 && eye_r.size() == 1)
          fit.Add(Vec3::UnitX(), Gt * (pos(eye_l[0]) - pos(eye_r[0])), 1.0);
        if (ref >= 0)
          fit.AddReference(Gt * Gs[f * J + static_cast<std::size_t>(idx[ref])] * C[ref]);
      }
    C[k] = fit.Solve();
    if (undetermined) NoteUndetermined(k, fit, undetermined);
  }
  return C;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const std::size_t i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

}  // namespace

// A map with left and right swapped makes the body its own mirror image, which no rotation
// undoes (and which the bone directions alone do not reveal). Seen in the take: the forward
// direction the hips and the spine give (left x up) must agree with the way the toes point
// (ankle -> foot), and the shoulders must lie to the same side as the hips. Throws ap::Error
// naming the joints when most frames disagree; skipped where the joints involved are unmapped.
void CheckNotMirrored(const std::vector<Vec3>& P, std::size_t F, std::size_t J,
                      const std::array<int, 22>& idx, const JointMap& map) {
  auto at = [&](std::size_t f, int k) { return P[f * J + static_cast<std::size_t>(idx[k])]; };
  auto mapped = [&](std::initializer_list<int> ks) {
    for (int k : ks)
      if (idx[k] < 0) return false;
    return true;
  };
  const int top = idx[smpl::kNeck] >= 0 ? smpl::kNeck : smpl::kHead;
  auto share_against = [&](auto&& agrees) {
    std::size_t against = 0;
    for (std::size_t f = 0; f < F; ++f) against += agrees(f) ? 0 : 1;
    return F ? static_cast<double>(against) / static_cast<double>(F) : 0.0;
  };
  auto side = [&](int l, int r) { return "'" + map.source[l] + "' / '" + map.source[r] + "'"; };
  char pct[32];
  if (mapped({0, 1, 2, 7, 8, 10, 11, top})) {
    const double share = share_against([&](std::size_t f) {
      const Vec3 forward = (at(f, 1) - at(f, 2)).cross(at(f, top) - at(f, 0));
      return forward.dot(at(f, 10) - at(f, 7) + at(f, 11) - at(f, 8)) >= 0;
    });
    std::snprintf(pct, sizeof pct, "%.0f%%", 100 * share);
    if (share > 0.5)
      throw Error("retarget: joint map '" + map.name + "' looks mirrored: with " + side(1, 2) +
                  " as left_hip / right_hip the toes point backwards in " + pct +
                  " of the frames; swap the left_* and right_* names");
  }
  if (mapped({1, 2, 16, 17})) {
    const double share = share_against(
        [&](std::size_t f) { return (at(f, 16) - at(f, 17)).dot(at(f, 1) - at(f, 2)) >= 0; });
    std::snprintf(pct, sizeof pct, "%.0f%%", 100 * share);
    if (share > 0.5)
      throw Error("retarget: joint map '" + map.name + "': the shoulders " + side(16, 17) +
                  " lie to the other side from the hips " + side(1, 2) + " in " + pct +
                  " of the frames; the arms' left and right are swapped");
  }
}

RetargetResult Retarget(const Motion& src, const JointMap& map, const RetargetOptions& options) {
  const Skeleton& S = src.skeleton;
  const Skeleton& T = Smpl22();
  const std::string err = S.Validate();
  if (!err.empty()) throw Error("retarget: source skeleton: " + err);
  if (options.rig_offsets && options.estimate_frames)
    throw Error(
        "retarget: the rig's frames are given (rig_offsets); they cannot also be estimated");
  RetargetResult r;
  r.source_index = SourceIndex(S, map);
  const auto& idx = r.source_index;

  // Each SMPL joint's frame is the source joint's turned by a constant C_k (G_smpl = G_src C_k),
  // estimated from the take's world-space geometry, so the result does not depend on how the
  // source rig orients its joint frames (docs/retarget.md).
  std::vector<TakePose> pose(1);
  pose[0].frames = src.num_frames;
  src.GlobalPose(&pose[0].G, &pose[0].P);
  const std::vector<Mat3>& Gs = pose[0].G;
  const std::vector<Vec3>& Ps = pose[0].P;
  const std::size_t F = src.num_frames, J = S.names.size();
  CheckNotMirrored(Ps, F, J, idx, map);
  r.rest = RestDeviation(S, idx);
  if (options.rig_offsets) {
    r.frames = RetargetResult::Frames::kGiven;
    r.offset = *options.rig_offsets;
  } else if (IsSmplRest(r.rest) && !options.estimate_frames) {
    r.frames = RetargetResult::Frames::kKept;
    r.offset.fill(Mat3::Identity());
  } else {
    r.frames = RetargetResult::Frames::kEstimated;
    r.offset = CanonicalOffsets(S, idx, pose, &r.undetermined);
  }

  // Body size from bone lengths along the source's chains (pose and joint-frame independent):
  // trunk chain plus mean leg.
  const std::vector<Vec3> P = T.RestPositions();
  auto path_length = [&](int a, int b) {  // source joints, a an ancestor of b
    double len = 0;
    for (int j = b; j != a; j = S.parents[j]) len += S.offsets[j].norm();
    return len;
  };
  auto chain_length = [&](const std::vector<int>& chain, bool source) {
    double len = 0;
    int prev = -1;
    for (int k : chain) {
      if (idx[k] < 0) continue;
      if (prev >= 0) len += source ? path_length(idx[prev], idx[k]) : (P[k] - P[prev]).norm();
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
  // the take, the lower of the two SMPL foot joints is at its contact height (kSmplFootContact)
  // in the frames where it is lowest (5th percentile), as it is when a sole is on the ground.
  std::vector<Vec3> pt;
  out.GlobalPose(nullptr, &pt);
  std::vector<double> low(F);
  for (std::size_t f = 0; f < F; ++f)
    low[f] = std::min(pt[f * 22 + smpl::kLeftFoot].y(), pt[f * 22 + smpl::kRightFoot].y());
  const double lift = kSmplFootContact - Percentile(low, 0.05);
  for (std::size_t f = 0; f < F; ++f) out.translations[f * 22].y() += lift;
  return r;
}

std::array<Mat3, 22> EstimateRigOffsets(const std::vector<Motion>& takes, const JointMap& map) {
  if (takes.empty()) throw Error("retarget: no takes to estimate the rig's frames from");
  const Skeleton& S = takes[0].skeleton;
  const std::string key = RigKey(S);
  for (const Motion& m : takes)
    if (RigKey(m.skeleton) != key)
      throw Error("retarget: the takes given for one rig have different skeletons");
  const std::array<int, 22> idx = SourceIndex(S, map);
  if (IsSmplRest(RestDeviation(S, idx))) {
    std::array<Mat3, 22> kept;
    kept.fill(Mat3::Identity());
    return kept;
  }
  std::vector<TakePose> poses(takes.size());
  for (std::size_t i = 0; i < takes.size(); ++i) {
    poses[i].frames = takes[i].num_frames;
    takes[i].GlobalPose(&poses[i].G, &poses[i].P);
  }
  return CanonicalOffsets(S, idx, poses, nullptr);
}

SmplRestDeviation MeasureSmplRest(const Skeleton& skeleton, const JointMap& map) {
  return RestDeviation(skeleton, SourceIndex(skeleton, map));
}

std::string RigKey(const Skeleton& s) {
  std::string key;
  char buf[96];
  for (int j = 0; j < s.size(); ++j) {
    const Vec3& o = s.offsets[static_cast<std::size_t>(j)];
    std::snprintf(buf, sizeof buf, " %d %.4g %.4g %.4g;", s.parents[static_cast<std::size_t>(j)],
                  o.x(), o.y(), o.z());
    key += s.names[static_cast<std::size_t>(j)] + buf;
  }
  return key;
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

  // Convention check: hinge axes and thigh twist of the result.
  double hinge_sum = 0, hinge_w = 0;
  for (int m : {smpl::kLeftKnee, smpl::kRightKnee, smpl::kLeftElbow, smpl::kRightElbow}) {
    const Hinge h = HingeOf(m);
    for (std::size_t f = 0; f < F; ++f) {
      const auto [axis, w] =
          HingeAxis(Pt[f * 22 + h.upper], Pt[f * 22 + h.middle], Pt[f * 22 + h.lower]);
      if (!(w > 0)) continue;
      hinge_sum += w * AngleDeg(axis, Gt[f * 22 + m] * h.axis);
      hinge_w += w;
    }
  }
  rep.hinge_axis_error_deg = hinge_w > 0 ? hinge_sum / hinge_w : 0;
  const std::vector<Vec3> P = Smpl22().RestPositions();
  for (int hip : {smpl::kLeftHip, smpl::kRightHip}) {
    const Vec3 bone = (P[hip + 3] - P[hip]).normalized();
    std::vector<double> twist(F);
    for (std::size_t f = 0; f < F; ++f) {
      const Quat q(r.motion.rotations[f * 22 + hip]);
      twist[f] = Rad2Deg(2.0 * std::atan2(q.vec().dot(bone), q.w()));
      if (twist[f] > 180) twist[f] -= 360;
      if (twist[f] < -180) twist[f] += 360;
    }
    rep.thigh_twist_deg = std::max(rep.thigh_twist_deg, std::abs(Percentile(twist, 0.5)));
  }
  return rep;
}

}  // namespace ap
