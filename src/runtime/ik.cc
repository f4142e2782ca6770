// Arm IK: analytic two-bone solve, Adam and Levenberg-Marquardt; see ik.h and docs/ik.md.
#include "runtime/ik.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <sstream>

namespace ap {

namespace {

constexpr int kJ = smpl::kNumJoints;

// Global rotations and positions of all 22 joints, on the stack (no allocation per frame).
struct Pose {
  Mat3 R[kJ];
  Vec3 p[kJ];
};

void Fk(const Skeleton& skel, const Mat3* L, const Vec3& root, Pose* out) {
  for (int j = 0; j < kJ; ++j) {
    const int parent = skel.parents[j];
    if (parent < 0) {
      out->R[j] = L[j];
      out->p[j] = root + skel.offsets[0];
    } else {
      out->R[j] = out->R[parent] * L[j];
      out->p[j] = out->p[parent] + out->R[parent] * skel.offsets[j];
    }
  }
}

bool Finite(const Vec3& v) { return v.allFinite(); }
bool Finite(const Mat3& m) { return m.allFinite(); }
// A rotation up to float rounding: finite, orthonormal within 1e-3, not a reflection.
bool IsRotation(const Mat3& R) {
  return Finite(R) && (R.transpose() * R - Mat3::Identity()).norm() < 1e-3 && R.determinant() > 0;
}

// Closest rotation for a tracked wrist orientation that is a rotation up to float rounding.
Mat3 Orthonormalized(const Mat3& m) { return QuaternionToMatrix(MatrixToQuaternion(m)); }

// Rotation taking the unit vector a onto the unit vector b about their common normal.
Mat3 MinimalRotation(const Vec3& a, const Vec3& b) {
  return Quat::FromTwoVectors(a, b).toRotationMatrix();
}

// Left Jacobian of SO(3): d Exp(theta + e) = [J_l(theta) e]_x Exp(theta) to first order.
Mat3 LeftJacobian(const Vec3& theta) {
  const double t2 = theta.squaredNorm();
  Mat3 K;
  K << 0, -theta.z(), theta.y(), theta.z(), 0, -theta.x(), -theta.y(), theta.x(), 0;
  double a, b;  // J = I + a K + b K^2
  if (t2 < 1e-8) {
    a = 0.5 - t2 / 24.0;
    b = 1.0 / 6.0 - t2 / 120.0;
  } else {
    const double t = std::sqrt(t2);
    a = (1.0 - std::cos(t)) / t2;
    b = (t - std::sin(t)) / (t2 * t);
  }
  return Mat3::Identity() + a * K + b * K * K;
}

Mat3 Skew(const Vec3& v) {
  Mat3 K;
  K << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return K;
}

// ---- analytic ----

// Swings the collar (when the target is beyond the arm's reach) so the shoulder comes closer,
// by at most max_angle. Returns true when it changed anything.
bool SwingCollar(const Skeleton& skel, const ArmJoints& arm, const Pose& pose, const Vec3& target,
                 double d_max, double max_angle, Mat3* L) {
  const Vec3 c = pose.p[arm.collar];
  const Vec3 cs = pose.p[arm.shoulder] - c;
  const Vec3 ct = target - c;
  if ((target - pose.p[arm.shoulder]).norm() <= d_max) return false;
  const double l = cs.norm(), D = ct.norm();
  const Vec3 axis = cs.cross(ct);
  if (!(l > 1e-9) || !(D > 1e-9) || !(axis.norm() > 1e-12 * l * D)) return false;
  const double psi = std::atan2(axis.norm(), cs.dot(ct));  // current angle collar->shoulder/target
  const double k = (l * l + D * D - d_max * d_max) / (2 * l * D);
  double theta = k >= 1 ? psi : psi - std::acos(std::max(-1.0, k));
  theta = std::clamp(theta, 0.0, max_angle);
  if (!(theta > 0)) return false;
  const Mat3 rot = Eigen::AngleAxisd(theta, axis.normalized()).toRotationMatrix();
  const Mat3& Rp = pose.R[skel.parents[arm.collar]];
  L[arm.collar] = Rp.transpose() * rot * Rp * L[arm.collar];
  return true;
}

// Two-bone solve of one arm on the pose (FK of L); writes the shoulder and elbow rotations.
// Two-bone solve of one limb (shoulder-elbow-wrist, or hip-knee-ankle) on the pose (FK of L);
// writes the upper two joints' rotations. rest_hinge: the middle joint's flexion axis in the
// upper joint's frame, used when the limb is straight (arms: upper arm x +Z; legs: +X).
void SolveTwoBone(const Skeleton& skel, const ArmJoints& arm, const Pose& pose, const Vec3& target,
                  double max_extension, const Vec3& rest_hinge, Mat3* L);

void SolveArmAnalytic(const Skeleton& skel, const ArmJoints& arm, const Pose& pose,
                      const Vec3& target, double max_extension, Mat3* L) {
  const Vec3& up = skel.offsets[arm.elbow];
  Vec3 h = up.cross(Vec3::UnitZ());
  if (!(h.norm() > 1e-6 * up.norm())) h = up.cross(Vec3::UnitX());
  SolveTwoBone(skel, arm, pose, target, max_extension, h, L);
}

void SolveTwoBone(const Skeleton& skel, const ArmJoints& arm, const Pose& pose, const Vec3& target,
                  double max_extension, const Vec3& rest_hinge, Mat3* L) {
  const Vec3 s = pose.p[arm.shoulder], e = pose.p[arm.elbow], w = pose.p[arm.wrist];
  const Mat3& Rs = pose.R[arm.shoulder];
  const Vec3 u = e - s, v = w - e;
  const double a = skel.offsets[arm.elbow].norm(), b = skel.offsets[arm.wrist].norm();
  const Vec3 D = target - s;
  const double d = D.norm();
  const double d_min = std::abs(a - b) + (1.0 - max_extension) * (a + b);
  const double d_max = max_extension * (a + b);
  const double dc = std::clamp(d, d_min, d_max);

  // 1. Elbow flexion about its hinge: the network's bend axis, or the rest-pose hinge when
  // straight.
  const Vec3 uxv = u.cross(v);
  const Vec3 n =
      uxv.norm() > 1e-3 * a * b ? Vec3(uxv.normalized()) : Vec3((Rs * rest_hinge).normalized());
  const Vec3 e1 = u / a, e2 = n.cross(e1);
  const double vx = v.dot(e1), vy = v.dot(e2);
  const double r = std::hypot(vx, vy);
  const double beta = std::atan2(vy, vx);  // current bend, in the plane normal to n
  const double c = std::clamp((dc * dc - a * a - b * b) / (2 * a * r), -1.0, 1.0);
  const double delta = std::acos(c) - beta;
  const Mat3 flex = Eigen::AngleAxisd(delta, n).toRotationMatrix();  // world, about the elbow
  L[arm.elbow] = Rs.transpose() * flex * Rs * L[arm.elbow];
  const Vec3 w1 = e + flex * v;

  // 2. Swing the whole arm about the shoulder so the wrist lands on the target, keeping the
  // elbow in the plane of the shoulder, the network's elbow and the target.
  const Vec3 x1 = (w1 - s).normalized();
  const Vec3 x2 = d > 1e-12 ? Vec3(D / d) : x1;
  const Mat3 swing = MinimalRotation(x1, x2);
  Vec3 y1 = u - u.dot(x1) * x1;
  Mat3 Q;
  if (!(y1.norm() > 1e-9 * a)) {
    Q = swing;  // elbow on the shoulder-wrist line: no swivel to keep
  } else {
    y1.normalize();
    Vec3 y2 = u - u.dot(x2) * x2;
    if (!(y2.norm() > 1e-9 * a)) y2 = swing * y1;  // network's elbow on the target line
    y2 = (y2 - y2.dot(x2) * x2).normalized();
    Mat3 F1, F2;
    F1 << x1, y1, x1.cross(y1);
    F2 << x2, y2, x2.cross(y2);
    Q = F2 * F1.transpose();
  }
  const Mat3& Rp = pose.R[skel.parents[arm.shoulder]];
  L[arm.shoulder] = Rp.transpose() * Q * Rp * L[arm.shoulder];
}

// ---- numerical solvers on one arm ----

constexpr int kMaxParams = 9;
using ParamVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxParams, 1>;
using Jac = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxParams>;

void LoadParams(const ArmModel& m, const Mat3* L, double* theta) {
  for (int k = 0; k < m.num_joints; ++k) {
    const Vec3 aa = MatrixToAxisAngle(L[m.joints[k]]);
    for (int i = 0; i < 3; ++i) theta[3 * k + i] = aa[i];
  }
}

void StoreParams(const ArmModel& m, const double* theta, Mat3* L) {
  for (int k = 0; k < m.num_joints; ++k)
    L[m.joints[k]] = AxisAngleToMatrix(Vec3(theta[3 * k], theta[3 * k + 1], theta[3 * k + 2]));
}

// Adam (Kingma & Ba, PyTorch defaults) on |wrist - target|^2. Returns the iterations run.
int SolveArmAdam(const ArmModel& m, const Vec3& target, int iterations, double lr, Mat3* L) {
  const int n = 3 * m.num_joints;
  double theta[kMaxParams], mom[kMaxParams] = {}, vel[kMaxParams] = {}, J[3 * kMaxParams];
  LoadParams(m, L, theta);
  const double b1 = 0.9, b2 = 0.999, eps = 1e-8;
  double b1t = 1, b2t = 1;
  for (int it = 0; it < iterations; ++it) {
    const Vec3 res = m.Wrist(theta, J) - target;
    b1t *= b1;
    b2t *= b2;
    for (int k = 0; k < n; ++k) {
      const double g = 2.0 * (J[3 * k] * res.x() + J[3 * k + 1] * res.y() + J[3 * k + 2] * res.z());
      mom[k] = b1 * mom[k] + (1 - b1) * g;
      vel[k] = b2 * vel[k] + (1 - b2) * g * g;
      const double mhat = mom[k] / (1 - b1t), vhat = vel[k] / (1 - b2t);
      theta[k] -= lr * mhat / (std::sqrt(vhat) + eps);
    }
  }
  StoreParams(m, theta, L);
  return iterations;
}

int Finish(const ArmModel& m, const ParamVec& x, Mat3* L, int iterations) {
  StoreParams(m, x.data(), L);
  return iterations;
}

// Levenberg-Marquardt on r = [wrist - target; sqrt(lambda) (theta - theta0)].
int SolveArmLm(const ArmModel& m, const Vec3& target, const ArmIkJob& job, Mat3* L) {
  const int n = 3 * m.num_joints;
  double theta0[kMaxParams], J[3 * kMaxParams];
  LoadParams(m, L, theta0);
  ParamVec x0 = Eigen::Map<ParamVec>(theta0, n), x = x0;
  const double lambda = job.lm_regularization;
  auto cost = [&](const ParamVec& p, Vec3* res, Jac* jac) {
    *res = m.Wrist(p.data(), jac ? J : nullptr) - target;
    if (jac) *jac = Eigen::Map<const Eigen::Matrix<double, 3, Eigen::Dynamic>>(J, 3, n);
    return res->squaredNorm() + lambda * (p - x0).squaredNorm();
  };
  Vec3 res;
  Jac jac(3, n);
  double f = cost(x, &res, &jac);
  double mu = -1;
  int it = 0;
  while (it < job.lm_iterations && res.norm() > job.lm_tolerance) {
    ++it;
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxParams, kMaxParams> H =
        jac.transpose() * jac;
    H.diagonal().array() += lambda;
    const ParamVec g = jac.transpose() * res + lambda * (x - x0);
    if (mu < 0) mu = 1e-3 * H.diagonal().maxCoeff();
    bool accepted = false;
    for (int tries = 0; tries < 8 && !accepted; ++tries) {
      auto A = H;
      A.diagonal().array() += mu;
      const ParamVec step = -A.ldlt().solve(g);
      const ParamVec xn = x + step;
      Vec3 rn;
      const double fn = cost(xn, &rn, nullptr);
      if (fn < f && std::isfinite(fn)) {
        x = xn;
        const double f_old = f;
        f = cost(x, &res, &jac);
        mu = std::max(mu / 3.0, 1e-12);
        accepted = true;
        // Converged to the regularised minimum: the cost no longer falls.
        if (f_old - f < 1e-6 * f_old) return Finish(m, x, L, it);
      } else {
        mu *= 4.0;
      }
    }
    if (!accepted) break;  // no descent step left: at a (regularised) minimum
  }
  return Finish(m, x, L, it);
}

bool Fail(std::string* why, const char* job, const std::string& msg) {
  if (why) *why = std::string(job) + ": " + msg;
  return false;
}

}  // namespace

const char* IkMethodName(IkMethod method) {
  switch (method) {
    case IkMethod::kAnalytic:
      return "analytic";
    case IkMethod::kAdam:
      return "adam";
    case IkMethod::kLevenbergMarquardt:
      return "lm";
  }
  return "unknown";
}

bool ParseIkMethod(const std::string& name, IkMethod* out) {
  if (name == "analytic") {
    *out = IkMethod::kAnalytic;
  } else if (name == "adam") {
    *out = IkMethod::kAdam;
  } else if (name == "lm" || name == "levenberg-marquardt") {
    *out = IkMethod::kLevenbergMarquardt;
  } else {
    return false;
  }
  return true;
}

ArmJoints SmplArm(int side) {
  return side == 0
             ? ArmJoints{smpl::kLeftCollar, smpl::kLeftShoulder, smpl::kLeftElbow, smpl::kLeftWrist}
             : ArmJoints{smpl::kRightCollar, smpl::kRightShoulder, smpl::kRightElbow,
                         smpl::kRightWrist};
}

ArmModel ArmModel::Make(const Skeleton& skel, const Mat3* L, const Vec3& root, int side,
                        bool with_collar) {
  Pose pose;
  Fk(skel, L, root, &pose);
  const ArmJoints arm = SmplArm(side);
  ArmModel m;
  m.num_joints = with_collar ? 3 : 2;
  int k = 0;
  if (with_collar) m.joints[k++] = arm.collar;
  m.joints[k++] = arm.shoulder;
  m.joints[k++] = arm.elbow;
  m.base_rotation = pose.R[skel.parents[m.joints[0]]];
  m.base_position = pose.p[m.joints[0]];
  for (int i = 1; i < m.num_joints; ++i) m.offsets[i - 1] = skel.offsets[m.joints[i]];
  m.offsets[m.num_joints - 1] = skel.offsets[arm.wrist];
  return m;
}

Vec3 ArmModel::Wrist(const double* theta, double* jacobian, Mat3* last_rotation) const {
  Mat3 parent_rot[3], jl[3];
  Vec3 pos[3];
  Mat3 R = base_rotation;
  Vec3 p = base_position;
  for (int k = 0; k < num_joints; ++k) {
    const Vec3 aa(theta[3 * k], theta[3 * k + 1], theta[3 * k + 2]);
    parent_rot[k] = R;
    pos[k] = p;
    if (jacobian) jl[k] = LeftJacobian(aa);
    R = R * AxisAngleToMatrix(aa);
    p = p + R * offsets[k];
  }
  if (jacobian) {
    // A change e of theta_k turns everything below joint k about its position by the world
    // angular vector w = R_parent J_l(theta_k) e, so d wrist = w x (wrist - p_k).
    for (int k = 0; k < num_joints; ++k) {
      const Mat3 Jk = -Skew(p - pos[k]) * parent_rot[k] * jl[k];
      Eigen::Map<Eigen::Matrix<double, 3, 3>>(jacobian + 9 * k) = Jk;
    }
  }
  if (last_rotation) *last_rotation = R;
  return p;
}

bool ArmIkJob::Validate(std::string* why) const {
  if (!skeleton) return Fail(why, "ArmIkJob", "skeleton is null");
  if (!local_rotations) return Fail(why, "ArmIkJob", "local_rotations is null");
  const Skeleton& s = *skeleton;
  if (s.parents.size() != kJ || s.offsets.size() != kJ) {
    std::ostringstream os;
    os << "skeleton has " << s.parents.size() << " parents and " << s.offsets.size()
       << " offsets; the arm IK needs the 22-joint SMPL topology";
    return Fail(why, "ArmIkJob", os.str());
  }
  if (s.parents[0] != -1) return Fail(why, "ArmIkJob", "skeleton joint 0 is not the root");
  for (int j = 1; j < kJ; ++j)
    if (s.parents[j] < 0 || s.parents[j] >= j) {
      std::ostringstream os;
      os << "skeleton joint " << j << " has parent " << s.parents[j]
         << "; parents must come before their children";
      return Fail(why, "ArmIkJob", os.str());
    }
  for (int side = 0; side < 2; ++side) {
    const ArmJoints a = SmplArm(side);
    if (s.parents[a.shoulder] != a.collar || s.parents[a.elbow] != a.shoulder ||
        s.parents[a.wrist] != a.elbow)
      return Fail(why, "ArmIkJob",
                  std::string("skeleton's ") + (side ? "right" : "left") +
                      " arm is not collar -> shoulder -> elbow -> wrist as in SMPL-22");
    for (int j : {a.collar, a.shoulder, a.elbow, a.wrist})
      if (!Finite(s.offsets[j])) return Fail(why, "ArmIkJob", "skeleton offsets are not finite");
    if (!(s.offsets[a.elbow].norm() > 1e-6) || !(s.offsets[a.wrist].norm() > 1e-6))
      return Fail(why, "ArmIkJob",
                  std::string("skeleton's ") + (side ? "right" : "left") +
                      " upper arm or forearm has zero length");
  }
  for (int j = 0; j < kJ; ++j)
    if (!Finite(local_rotations[j]) || !Finite(s.offsets[j])) {
      std::ostringstream os;
      os << "local rotation or offset of joint " << j << " is not finite";
      return Fail(why, "ArmIkJob", os.str());
    }
  if (!Finite(root_translation)) return Fail(why, "ArmIkJob", "root_translation is not finite");
  for (int side = 0; side < 2; ++side) {
    const char* name = side ? "right" : "left";
    if (!Finite(target_wrist[side]))
      return Fail(
          why, "ArmIkJob",
          std::string("target_wrist[") + std::to_string(side) + "] (" + name + ") is not finite");
    if (const Mat3* R = target_wrist_rotation[side]) {
      if (!IsRotation(*R))
        return Fail(why, "ArmIkJob",
                    std::string("target_wrist_rotation[") + std::to_string(side) + "] (" + name +
                        ") is not a rotation matrix");
    }
  }
  switch (method) {
    case IkMethod::kAnalytic:
      if (!(max_extension > 0.5 && max_extension <= 1.0))
        return Fail(why, "ArmIkJob", "max_extension must be in (0.5, 1]");
      if (use_collars && !(max_collar_angle >= 0 && max_collar_angle <= kPi))
        return Fail(why, "ArmIkJob", "max_collar_angle must be in [0, pi]");
      break;
    case IkMethod::kAdam:
      if (iterations < 0 || iterations > 1000000)
        return Fail(why, "ArmIkJob", "iterations must be in [0, 1e6]");
      if (!(learning_rate > 0 && std::isfinite(learning_rate)))
        return Fail(why, "ArmIkJob", "learning_rate must be positive and finite");
      break;
    case IkMethod::kLevenbergMarquardt:
      if (lm_iterations < 0 || lm_iterations > 1000000)
        return Fail(why, "ArmIkJob", "lm_iterations must be in [0, 1e6]");
      if (!(lm_regularization >= 0 && std::isfinite(lm_regularization)))
        return Fail(why, "ArmIkJob", "lm_regularization must be non-negative and finite");
      if (!(lm_tolerance >= 0 && std::isfinite(lm_tolerance)))
        return Fail(why, "ArmIkJob", "lm_tolerance must be non-negative and finite");
      break;
    default:
      return Fail(why, "ArmIkJob", "unknown method");
  }
  return true;
}

bool ArmIkJob::Run(IkResult* result) const {
  if (!Validate(nullptr)) return false;
  const Skeleton& skel = *skeleton;
  Mat3* L = local_rotations;
  Pose pose;
  Fk(skel, L, root_translation, &pose);
  IkResult res;
  for (int side = 0; side < 2; ++side)
    res.error_before[side] = (pose.p[SmplArm(side).wrist] - target_wrist[side]).norm();

  switch (method) {
    case IkMethod::kAnalytic: {
      if (use_collars) {
        bool moved = false;
        for (int side = 0; side < 2; ++side) {
          const ArmJoints arm = SmplArm(side);
          const double reach =
              max_extension * (skel.offsets[arm.elbow].norm() + skel.offsets[arm.wrist].norm());
          moved |= SwingCollar(skel, arm, pose, target_wrist[side], reach, max_collar_angle, L);
        }
        if (moved) Fk(skel, L, root_translation, &pose);
      }
      // The two arms share no joints below spine3, so both solve on the same FK.
      for (int side = 0; side < 2; ++side)
        SolveArmAnalytic(skel, SmplArm(side), pose, target_wrist[side], max_extension, L);
      res.iterations = 1;
      break;
    }
    case IkMethod::kAdam:
      for (int side = 0; side < 2; ++side) {
        const ArmModel m = ArmModel::Make(skel, L, root_translation, side, use_collars);
        res.iterations = SolveArmAdam(m, target_wrist[side], iterations, learning_rate, L);
      }
      break;
    case IkMethod::kLevenbergMarquardt:
      for (int side = 0; side < 2; ++side) {
        const ArmModel m = ArmModel::Make(skel, L, root_translation, side, use_collars);
        res.iterations = std::max(res.iterations, SolveArmLm(m, target_wrist[side], *this, L));
      }
      break;
  }

  Fk(skel, L, root_translation, &pose);
  for (int side = 0; side < 2; ++side) {
    const ArmJoints arm = SmplArm(side);
    if (const Mat3* T = target_wrist_rotation[side])
      L[arm.wrist] = pose.R[arm.elbow].transpose() * Orthonormalized(*T);
    res.error_after[side] = (pose.p[arm.wrist] - target_wrist[side]).norm();
  }
  if (result) *result = res;
  return true;
}

namespace {

// The checks the leg and spine jobs share: a skeleton of SMPL-22's topology, finite offsets and a
// finite pose.
bool ValidSmplPose(const Skeleton* skeleton, const Mat3* local_rotations, const char* job,
                   std::string* why) {
  if (!skeleton) return Fail(why, job, "skeleton is null");
  if (!local_rotations) return Fail(why, job, "local_rotations is null");
  const Skeleton& s = *skeleton;
  if (s.parents.size() != kJ || s.offsets.size() != kJ || s.parents != Smpl22().parents)
    return Fail(why, job, "the skeleton must have the 22-joint SMPL topology");
  for (int j = 0; j < kJ; ++j)
    if (!Finite(local_rotations[j]) || !Finite(s.offsets[j]))
      return Fail(why, job,
                  "local rotation or offset of joint " + std::to_string(j) + " is not finite");
  return true;
}

}  // namespace

bool FloorIkJob::Validate(std::string* why) const {
  if (!ValidSmplPose(skeleton, local_rotations, "FloorIkJob", why)) return false;
  const Skeleton& s = *skeleton;
  for (int side = 0; side < 2; ++side)
    for (int j : {smpl::kLeftKnee + side, smpl::kLeftAnkle + side})
      if (!(s.offsets[j].norm() > 1e-6))
        return Fail(why, "FloorIkJob",
                    std::string("skeleton's ") + (side ? "right" : "left") +
                        " thigh or shin has zero length");
  if (!Finite(root_translation)) return Fail(why, "FloorIkJob", "root_translation is not finite");
  if (!std::isfinite(floor_y) || !std::isfinite(min_ankle_height) ||
      !std::isfinite(min_foot_height) || min_ankle_height < 0 || min_foot_height < 0)
    return Fail(why, "FloorIkJob", "floor_y and the minimum heights must be finite (heights >= 0)");
  return true;
}

bool FloorIkJob::Run(double lifted[2]) const {
  if (!Validate(nullptr)) return false;
  const Skeleton& skel = *skeleton;
  Mat3* L = local_rotations;
  Pose pose;
  Fk(skel, L, root_translation, &pose);
  for (int side = 0; side < 2; ++side) {
    const ArmJoints leg{smpl::kPelvis, smpl::kLeftHip + side, smpl::kLeftKnee + side,
                        smpl::kLeftAnkle + side};
    const int foot = smpl::kLeftFoot + side;
    const double lift = std::max({0.0, floor_y + min_ankle_height - pose.p[leg.wrist].y(),
                                  floor_y + min_foot_height - pose.p[foot].y()});
    if (lifted) lifted[side] = lift;
    if (!(lift > 0)) continue;
    const Mat3 ankle_global = pose.R[leg.wrist];
    SolveTwoBone(skel, leg, pose, pose.p[leg.wrist] + Vec3(0, lift, 0), 0.9999, Vec3::UnitX(), L);
    Pose after;
    Fk(skel, L, root_translation, &after);
    L[leg.wrist] = after.R[leg.elbow].transpose() * ankle_global;  // the foot keeps its angle
  }
  return true;
}

bool SpineIkJob::Validate(std::string* why) const {
  if (!ValidSmplPose(skeleton, local_rotations, "SpineIkJob", why)) return false;
  if (!root_translation) return Fail(why, "SpineIkJob", "root_translation is null");
  if (!Finite(target_pelvis) || !Finite(target_head))
    return Fail(why, "SpineIkJob", "target_pelvis or target_head is not finite");
  if (!IsRotation(target_pelvis_rotation))
    return Fail(why, "SpineIkJob", "target_pelvis_rotation is not a rotation");
  return true;
}

bool SpineIkJob::Run(double* pelvis_error) const {
  if (!Validate(nullptr)) return false;
  const Skeleton& skel = *skeleton;
  Mat3* L = local_rotations;
  Pose pose;
  Fk(skel, L, Vec3::Zero(), &pose);
  // Kept from the pose: the chest's orientation (as the start of the spine's turn), and the
  // head's, the thighs' and the upper arms' (exactly).
  const Mat3 chest_global = pose.R[smpl::kSpine3], head_global = pose.R[smpl::kHead];
  const Mat3 thigh_global[2] = {pose.R[smpl::kLeftHip], pose.R[smpl::kRightHip]};
  const Mat3 arm_global[2] = {pose.R[smpl::kLeftShoulder], pose.R[smpl::kRightShoulder]};
  L[smpl::kPelvis] = Orthonormalized(target_pelvis_rotation);
  for (int side = 0; side < 2; ++side)
    L[smpl::kLeftHip + side] = L[smpl::kPelvis].transpose() * thigh_global[side];
  const Vec3 root = target_pelvis - skel.offsets[0];
  Fk(skel, L, root, &pose);
  // Turns joint j in the world frame by the part `share` of `full`; pose follows.
  const auto turn_joint = [&](int j, const Eigen::AngleAxisd& full, double share) {
    const Mat3 turn = Eigen::AngleAxisd(share * full.angle(), full.axis()).toRotationMatrix();
    const Mat3& Rp = pose.R[skel.parents[j]];
    L[j] = Rp.transpose() * turn * Rp * L[j];
    Fk(skel, L, root, &pose);
  };
  const int spine[3] = {smpl::kSpine1, smpl::kSpine2, smpl::kSpine3};
  const double share[3] = {1.0 / 3, 1.0 / 2, 1.0};  // of what is left: a third of the turn each
  // 1. The chest back to the pose's orientation.
  for (int k = 0; k < 3; ++k)
    turn_joint(spine[k], Eigen::AngleAxisd(chest_global * pose.R[smpl::kSpine3].transpose()),
               share[k]);
  // 2. The swing of spine1 -> head onto spine1 -> target head, shared the same way; then spine1
  // makes up what the turns about the upper joints left off the line.
  for (int k = 0; k < 4; ++k) {
    const Vec3 from = pose.p[smpl::kHead] - pose.p[smpl::kSpine1];
    const Vec3 to = target_head - pose.p[smpl::kSpine1];
    if (!(from.norm() > 1e-6) || !(to.norm() > 1e-6)) break;
    turn_joint(k < 3 ? spine[k] : smpl::kSpine1, Eigen::AngleAxisd(Quat::FromTwoVectors(from, to)),
               k < 3 ? share[k] : 1.0);
  }
  L[smpl::kHead] = pose.R[smpl::kNeck].transpose() * head_global;
  for (int side = 0; side < 2; ++side) {
    const ArmJoints arm = SmplArm(side);
    L[arm.shoulder] = pose.R[arm.collar].transpose() * arm_global[side];
  }
  Fk(skel, L, root, &pose);
  // The head onto its target along the line; the pelvis moves with it.
  *root_translation = root + (target_head - pose.p[smpl::kHead]);
  if (pelvis_error) *pelvis_error = (*root_translation - root).norm();
  return true;
}

bool FootPlantJob::Validate(std::string* why) const {
  if (!state) return Fail(why, "FootPlantJob", "state is null");
  if (!legs.Validate(why)) return false;
  if (!(dt > 0 && dt <= 10)) return Fail(why, "FootPlantJob", "dt must be in (0, 10] seconds");
  for (double v :
       {contact_height, contact_speed, release_height, release_distance, ease_s, anchor_follow_s})
    if (!(v >= 0 && std::isfinite(v)))
      return Fail(why, "FootPlantJob",
                  "the contact and release thresholds must be finite and >= 0");
  if (release_height < contact_height)
    return Fail(why, "FootPlantJob", "release_height must be at least contact_height");
  if (!(stand_probability_off >= 0 && stand_probability_off <= stand_probability_on &&
        stand_probability_on <= 1))
    return Fail(why, "FootPlantJob", "the stand probabilities must satisfy 0 <= off <= on <= 1");
  if (stand_probability)
    for (int side = 0; side < 2; ++side)
      if (!(stand_probability[side] >= 0 && stand_probability[side] <= 1))
        return Fail(why, "FootPlantJob", "a stand probability is not in [0, 1]");
  return true;
}

bool FootPlantJob::Run() const {
  if (!Validate(nullptr)) return false;
  const Skeleton& skel = *legs.skeleton;
  Mat3* L = legs.local_rotations;
  const Vec3& root_translation = legs.root_translation;
  Pose pose;
  Fk(skel, L, root_translation, &pose);
  const auto horizontal = [](const Vec3& v) { return std::hypot(v.x(), v.z()); };
  for (int side = 0; side < 2; ++side) {
    FootPlantState::Foot& f = state->foot[side];
    const ArmJoints leg{smpl::kPelvis, smpl::kLeftHip + side, smpl::kLeftKnee + side,
                        smpl::kLeftAnkle + side};
    const Vec3 ankle = pose.p[leg.wrist];
    const double height = pose.p[smpl::kLeftFoot + side].y() - legs.floor_y - kSmplFootContact;
    const double speed = f.have_last ? horizontal(ankle - f.last_ankle) / dt : 1e300;
    f.last_ankle = ankle;
    f.have_last = true;
    // Where the ankle is now: the anchor, or the pose's plus what is left of a release.
    const double w = f.release_left_s > 0 && ease_s > 0 ? f.release_left_s / ease_s : 0.0;
    const double eased = w * w * (3 - 2 * w);  // smoothstep from 1 at the release to 0
    const Vec3 now = f.planted ? f.anchor : ankle + eased * f.release_offset;
    // A leg that cannot reach its anchor any more lets go too (it would stretch straight).
    const double reach = 0.999 * (skel.offsets[leg.elbow].norm() + skel.offsets[leg.wrist].norm());
    const bool lifted = stand_probability && stand_probability[side] < stand_probability_off;
    const bool stands = stand_probability ? stand_probability[side] >= stand_probability_on &&
                                                height < release_height
                                          : height < contact_height && speed < contact_speed;
    if (f.planted &&
        (lifted || height > release_height || horizontal(ankle - f.anchor) > release_distance ||
         (f.anchor - pose.p[leg.shoulder]).norm() > reach)) {
      f.planted = false;
      f.release_offset = f.anchor - ankle;
      f.release_left_s = ease_s;
    } else if (!f.planted && stands) {
      f.planted = true;
      f.anchor = now;  // where the foot is, so planting never jumps
      f.release_left_s = 0;
    } else if (!f.planted) {
      f.release_left_s = std::max(0.0, f.release_left_s - dt);
    } else if (anchor_follow_s > 0) {
      f.anchor += (1 - std::exp(-dt / anchor_follow_s)) * (ankle - f.anchor);
    }
    const Vec3 target = f.planted ? f.anchor : now;
    if (!((target - ankle).norm() > 1e-9)) continue;
    const Mat3 ankle_global = pose.R[leg.wrist];
    SolveTwoBone(skel, leg, pose, target, 0.9999, Vec3::UnitX(), L);
    Pose after;
    Fk(skel, L, root_translation, &after);
    L[leg.wrist] = after.R[leg.elbow].transpose() * ankle_global;  // the foot keeps its angle
  }
  return true;
}

}  // namespace ap
