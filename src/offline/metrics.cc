// Evaluation metrics; see metrics.h and PROTOCOLS.md for the definitions.
#include "offline/metrics.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include "core/error.h"
#include "core/skeleton.h"

namespace ap {

namespace {
constexpr int kJ = 22;
const std::vector<int> kAll = {0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10,
                               11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
const std::vector<int> kHands = {20, 21};
const std::vector<int> kUpper = {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
const std::vector<int> kLower = {0, 1, 2, 4, 5, 7, 8, 10, 11};

double Wrap(double a) { return std::remainder(a, 2 * kPi); }  // into [-pi, pi]

// The mean of `values` over `joints`.
double GroupMean(const std::array<double, kJ>& values, const std::vector<int>& joints) {
  double sum = 0;
  for (int j : joints) sum += values[j];
  return sum / static_cast<double>(joints.size());
}

// Position error of each joint in frame f, cm.
std::array<double, kJ> FrameErrors(const std::vector<Vec3>& a, const std::vector<Vec3>& b,
                                   std::size_t f) {
  std::array<double, kJ> e;
  for (int j = 0; j < kJ; ++j) e[j] = 100.0 * (a[f * kJ + j] - b[f * kJ + j]).norm();
  return e;
}

void CheckShapes(const std::string& name, std::size_t n, std::initializer_list<std::size_t> sizes,
                 double fps) {
  bool ok = n % kJ == 0;
  for (std::size_t s : sizes) ok = ok && s == n;
  if (!ok)
    throw Error("metrics: " + name + ": prediction and ground truth must both be frames x 22");
  if (!(fps > 0)) throw Error("metrics: fps must be positive");
}

double Jitter(const std::vector<Vec3>& p, std::size_t F, double fps) {
  if (F < 4) return 0;
  double sum = 0;
  for (std::size_t t = 0; t + 3 < F; ++t)
    for (int j = 0; j < kJ; ++j)
      sum +=
          (p[(t + 3) * kJ + j] - 3 * p[(t + 2) * kJ + j] + 3 * p[(t + 1) * kJ + j] - p[t * kJ + j])
              .norm();
  return sum / static_cast<double>((F - 3) * kJ) * fps * fps * fps / 100.0;
}
}  // namespace

SequenceMetrics ComputeMetrics(const std::string& name, const std::vector<Vec3>& pred_pos,
                               const std::vector<Vec3>& gt_pos, const std::vector<Vec3>& pred_aa,
                               const std::vector<Vec3>& gt_aa, double fps) {
  const std::size_t F = gt_pos.size() / kJ;
  CheckShapes(name, gt_pos.size(), {pred_pos.size(), pred_aa.size(), gt_aa.size()}, fps);
  SequenceMetrics m;
  m.name = name;
  m.frames = F;
  if (F == 0) return m;
  for (std::size_t f = 0; f < F; ++f) {
    const auto e = FrameErrors(pred_pos, gt_pos, f);
    for (int j = 0; j < kJ; ++j) m.joint_pe_cm[j] += e[j];
  }
  for (double& e : m.joint_pe_cm) e /= static_cast<double>(F);
  m.mpjpe_cm = GroupMean(m.joint_pe_cm, kAll);
  m.hpe_cm = GroupMean(m.joint_pe_cm, kHands);
  m.upe_cm = GroupMean(m.joint_pe_cm, kUpper);
  m.lpe_cm = GroupMean(m.joint_pe_cm, kLower);
  m.rootpe_cm = m.joint_pe_cm[0];
  double rot = 0, geo = 0;
  for (std::size_t f = 0; f < F; ++f)
    for (int j = 1; j < kJ; ++j) {
      const Vec3& a = pred_aa[f * kJ + j];
      const Vec3& b = gt_aa[f * kJ + j];
      for (int c = 0; c < 3; ++c) rot += std::abs(Wrap(b[c] - a[c]));
      const Mat3 d = AxisAngleToMatrix(a).transpose() * AxisAngleToMatrix(b);
      geo += MatrixToAxisAngle(d).norm();
    }
  m.mpjre_deg = Rad2Deg(rot / static_cast<double>(F * 63));
  m.mpjre_geodesic_deg = Rad2Deg(geo / static_cast<double>(F * 21));
  if (F >= 2) {
    double v = 0, skate = 0;
    std::size_t n_skate = 0;
    for (std::size_t t = 0; t + 1 < F; ++t) {
      for (int j = 0; j < kJ; ++j) {
        const Vec3 dp = pred_pos[(t + 1) * kJ + j] - pred_pos[t * kJ + j];
        const Vec3 dg = gt_pos[(t + 1) * kJ + j] - gt_pos[t * kJ + j];
        const double e = (dp - dg).norm();
        v += e;
        m.joint_ve_cms[j] += e;
      }
      for (int j : {10, 11}) {
        if (!FootStands(gt_pos[t * kJ + j], gt_pos[(t + 1) * kJ + j], fps)) continue;
        Vec3 dp = pred_pos[(t + 1) * kJ + j] - pred_pos[t * kJ + j];
        dp.y() = 0;
        skate += dp.norm();
        ++n_skate;
      }
    }
    m.mpjve_cms = 100.0 * v / static_cast<double>((F - 1) * kJ) * fps;
    for (double& e : m.joint_ve_cms) e *= 100.0 / static_cast<double>(F - 1) * fps;
    m.foot_skate_cms = n_skate ? 100.0 * skate / static_cast<double>(n_skate) * fps : 0.0;
  }
  m.jitter = Jitter(pred_pos, F, fps);
  m.jitter_gt = Jitter(gt_pos, F, fps);
  auto penetration = [&](const std::vector<Vec3>& p) {
    double sum = 0;
    for (std::size_t f = 0; f < F; ++f)
      sum += std::max(0.0, kSmplFootContact - std::min(p[f * kJ + 10].y(), p[f * kJ + 11].y()));
    return 100.0 * sum / static_cast<double>(F);
  };
  m.floor_penetration_cm = penetration(pred_pos);
  m.floor_penetration_gt_cm = penetration(gt_pos);
  return m;
}

SequenceMetrics CompareMotions(const std::string& name, const Motion& pred, const Motion& gt) {
  constexpr int J = smpl::kNumJoints;
  if (pred.num_joints() != J || gt.num_joints() != J)
    throw Error(name + ": metrics need SMPL-22 motions (" + std::to_string(pred.num_joints()) +
                " and " + std::to_string(gt.num_joints()) + " joints)");
  if (!(std::abs(pred.fps - gt.fps) <= 1e-6 * gt.fps))
    throw Error(name + ": the prediction is at " + std::to_string(pred.fps) +
                " Hz, the ground truth at " + std::to_string(gt.fps) + " Hz");
  const std::size_t n = std::min(pred.num_frames, gt.num_frames) * J;
  if (n == 0) throw Error(name + ": no frame to compare");
  std::vector<Vec3> pp, gp, pa(n), ga(n);
  pred.GlobalPose(nullptr, &pp);
  gt.GlobalPose(nullptr, &gp);
  pp.resize(n);
  gp.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    pa[k] = MatrixToAxisAngle(pred.rotations[k]);
    ga[k] = MatrixToAxisAngle(gt.rotations[k]);
  }
  return ComputeMetrics(name, pp, gp, pa, ga, gt.fps);
}

SequenceMetrics AverageMetrics(const std::vector<SequenceMetrics>& all) {
  SequenceMetrics m;
  m.name = "mean";
  if (all.empty()) return m;
  double* fields[] = {&m.mpjre_deg,
                      &m.mpjre_geodesic_deg,
                      &m.mpjpe_cm,
                      &m.mpjve_cms,
                      &m.jitter,
                      &m.jitter_gt,
                      &m.hpe_cm,
                      &m.upe_cm,
                      &m.lpe_cm,
                      &m.rootpe_cm,
                      &m.foot_skate_cms,
                      &m.floor_penetration_cm,
                      &m.floor_penetration_gt_cm};
  for (const auto& s : all) {
    const double* src[] = {&s.mpjre_deg,
                           &s.mpjre_geodesic_deg,
                           &s.mpjpe_cm,
                           &s.mpjve_cms,
                           &s.jitter,
                           &s.jitter_gt,
                           &s.hpe_cm,
                           &s.upe_cm,
                           &s.lpe_cm,
                           &s.rootpe_cm,
                           &s.foot_skate_cms,
                           &s.floor_penetration_cm,
                           &s.floor_penetration_gt_cm};
    for (std::size_t i = 0; i < std::size(fields); ++i) *fields[i] += *src[i];
    for (int j = 0; j < kJ; ++j) {
      m.joint_pe_cm[j] += s.joint_pe_cm[j];
      m.joint_ve_cms[j] += s.joint_ve_cms[j];
    }
    m.frames += s.frames;
  }
  for (double* f : fields) *f /= static_cast<double>(all.size());
  for (double& e : m.joint_pe_cm) e /= static_cast<double>(all.size());
  for (double& e : m.joint_ve_cms) e /= static_cast<double>(all.size());
  return m;
}

ErrorTrace ComputeErrorTrace(const std::string& name, const std::vector<Vec3>& pred_pos,
                             const std::vector<Vec3>& gt_pos, double fps) {
  CheckShapes(name, gt_pos.size(), {pred_pos.size()}, fps);
  ErrorTrace t;
  t.name = name;
  t.fps = fps;
  const std::size_t F = gt_pos.size() / kJ;
  for (std::size_t f = 0; f < F; ++f) {
    const auto e = FrameErrors(pred_pos, gt_pos, f);
    t.mpjpe_cm.push_back(GroupMean(e, kAll));
    t.hpe_cm.push_back(GroupMean(e, kHands));
  }
  return t;
}

}  // namespace ap
