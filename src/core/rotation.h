// Rotations: axis-angle, quaternion, matrix, Euler angles in any BVH channel order, the 6D
// representation of Zhou et al. (first two columns of the matrix), and slerp.
// Single-rotation functions are templates on the scalar; the batched forms work on flat arrays
// (n rotations, matrices row-major) so datasets, the trainer and the runtime share them.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <string>

namespace ap {

template <typename T>
using Mat3T = Eigen::Matrix<T, 3, 3>;
template <typename T>
using Vec3T = Eigen::Matrix<T, 3, 1>;
template <typename T>
using QuatT = Eigen::Quaternion<T>;
template <typename T>
using Vec6T = Eigen::Matrix<T, 6, 1>;

using Mat3 = Mat3T<double>;
using Vec3 = Vec3T<double>;
using Quat = QuatT<double>;
using Vec6 = Vec6T<double>;

// ---- axis-angle (rotation vector: axis * angle in radians) ----

// Rodrigues' formula; a Taylor series below 1e-4 rad keeps it exact near zero.
template <typename T>
Mat3T<T> AxisAngleToMatrix(const Vec3T<T>& aa) {
  const T theta2 = aa.squaredNorm();
  const T theta = std::sqrt(theta2);
  Mat3T<T> K;
  K << T(0), -aa.z(), aa.y(), aa.z(), T(0), -aa.x(), -aa.y(), aa.x(), T(0);
  T a, b;  // R = I + a K + b K^2 with a = sin(t)/t, b = (1 - cos t)/t^2
  if (theta < T(1e-4)) {
    a = T(1) - theta2 / T(6);
    b = T(0.5) - theta2 / T(24);
  } else {
    a = std::sin(theta) / theta;
    b = (T(1) - std::cos(theta)) / theta2;
  }
  return Mat3T<T>::Identity() + a * K + b * K * K;
}

// Quaternion to rotation vector, angle in [0, pi]. Uses atan2 so it is accurate near 0 and pi.
template <typename T>
Vec3T<T> QuaternionToAxisAngle(const QuatT<T>& q_in) {
  QuatT<T> q = q_in.normalized();
  if (q.w() < T(0)) q.coeffs() = -q.coeffs();
  const Vec3T<T> v = q.vec();
  const T s = v.norm();
  const T angle = T(2) * std::atan2(s, q.w());
  if (s < T(1e-12)) return v * T(2);  // angle ~ 2 s, direction v / s
  return v * (angle / s);
}

template <typename T>
QuatT<T> AxisAngleToQuaternion(const Vec3T<T>& aa) {
  const T theta = aa.norm();
  const T half = theta / T(2);
  // sin(theta/2)/theta, with its series near zero.
  const T k = theta < T(1e-6) ? T(0.5) - theta * theta / T(48) : std::sin(half) / theta;
  return QuatT<T>(std::cos(half), aa.x() * k, aa.y() * k, aa.z() * k);
}

// Matrix to quaternion (Shepperd's method via Eigen), positive w.
template <typename T>
QuatT<T> MatrixToQuaternion(const Mat3T<T>& R) {
  QuatT<T> q(R);
  q.normalize();
  if (q.w() < T(0)) q.coeffs() = -q.coeffs();
  return q;
}

template <typename T>
Mat3T<T> QuaternionToMatrix(const QuatT<T>& q) {
  return q.normalized().toRotationMatrix();
}

template <typename T>
Vec3T<T> MatrixToAxisAngle(const Mat3T<T>& R) {
  return QuaternionToAxisAngle(MatrixToQuaternion(R));
}

// ---- 6D representation: [R(:,0); R(:,1)] ----

template <typename T>
Vec6T<T> MatrixToSixD(const Mat3T<T>& R) {
  Vec6T<T> d;
  d << R.col(0), R.col(1);
  return d;
}

// Gram-Schmidt: normalise the first column, remove its part from the second, cross for the
// third. Degenerate input (zero or parallel columns) falls back to a valid frame, never NaN.
template <typename T>
Mat3T<T> SixDToMatrix(const Vec6T<T>& d) {
  Vec3T<T> a = d.template head<3>();
  Vec3T<T> b = d.template tail<3>();
  const T eps = T(1e-12);
  T na = a.norm();
  if (!(na > eps)) {
    a = Vec3T<T>::UnitX();
    na = T(1);
  }
  const Vec3T<T> x = a / na;
  Vec3T<T> y = b - x.dot(b) * x;
  T ny = y.norm();
  if (!(ny > eps)) {  // pick any unit vector orthogonal to x
    y = std::abs(x.x()) < T(0.9) ? Vec3T<T>(Vec3T<T>::UnitX().cross(x))
                                 : Vec3T<T>(Vec3T<T>::UnitY().cross(x));
    ny = y.norm();
  }
  y /= ny;
  Mat3T<T> R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = x.cross(y);
  return R;
}

// ---- Euler angles in a BVH channel order ----

// An order of three distinct axes, e.g. "ZXY" for CHANNELS ... Zrotation Xrotation Yrotation.
// BVH applies the channels left to right as intrinsic rotations: R = R_Z(a0) R_X(a1) R_Y(a2).
struct EulerOrder {
  int axis[3] = {2, 0, 1};
  // Parses "ZXY" (case-insensitive). Returns false for anything that is not a permutation of
  // three distinct axes X, Y, Z.
  static bool Parse(const std::string& s, EulerOrder* out);
  std::string Name() const;
};

template <typename T>
Mat3T<T> AxisRotation(int axis, T angle) {
  return Eigen::AngleAxis<T>(angle, Vec3T<T>::Unit(axis)).toRotationMatrix();
}

// angles in radians, in the order's sequence.
template <typename T>
Mat3T<T> EulerToMatrix(const Vec3T<T>& angles, const EulerOrder& order) {
  return AxisRotation(order.axis[0], angles[0]) * AxisRotation(order.axis[1], angles[1]) *
         AxisRotation(order.axis[2], angles[2]);
}

// Inverse of EulerToMatrix with the middle angle in [-pi/2, pi/2]. At gimbal lock the third
// angle is set to zero and the first takes the whole rotation about the shared axis.
template <typename T>
Vec3T<T> MatrixToEuler(const Mat3T<T>& R, const EulerOrder& order) {
  const int i = order.axis[0], j = order.axis[1], k = order.axis[2];
  // sign = +1 for an even permutation (XYZ, YZX, ZXY), -1 for odd.
  const T sign = ((j - i + 3) % 3 == 1) ? T(1) : T(-1);
  Vec3T<T> e;
  const T s = std::clamp(sign * R(i, k), T(-1), T(1));
  e[1] = std::asin(s);
  const T c = std::sqrt(R(i, j) * R(i, j) + R(i, i) * R(i, i));
  if (c > T(1e-9)) {
    e[0] = std::atan2(-sign * R(j, k), R(k, k));
    e[2] = std::atan2(-sign * R(i, j), R(i, i));
  } else {
    e[2] = T(0);
    e[0] = std::atan2(sign * R(k, j), R(j, j));
  }
  return e;
}

// ---- interpolation ----

// Shortest-path slerp; t in [0, 1].
template <typename T>
QuatT<T> Slerp(const QuatT<T>& a, const QuatT<T>& b, T t) {
  return a.normalized().slerp(t, b.normalized()).normalized();
}

// ---- batched forms over n rotations (matrices row-major, 9 values each) ----

template <typename T>
void AxisAngleToMatrix(const T* aa, T* R, std::size_t n);
template <typename T>
void MatrixToAxisAngle(const T* R, T* aa, std::size_t n);
template <typename T>
void MatrixToSixD(const T* R, T* sixd, std::size_t n);
template <typename T>
void SixDToMatrix(const T* sixd, T* R, std::size_t n);
template <typename T>
void QuaternionToMatrix(const T* wxyz, T* R, std::size_t n);
template <typename T>
void MatrixToQuaternion(const T* R, T* wxyz, std::size_t n);

// Row-major 3x3 view helpers for flat arrays.
template <typename T>
using RowMat3T = Eigen::Matrix<T, 3, 3, Eigen::RowMajor>;
template <typename T>
Mat3T<T> LoadMat3(const T* p) {
  return Eigen::Map<const RowMat3T<T>>(p);
}
template <typename T>
void StoreMat3(const Mat3T<T>& R, T* p) {
  Eigen::Map<RowMat3T<T>> out(p);
  out = R;
}

constexpr double kPi = 3.14159265358979323846;
inline double Deg2Rad(double d) { return d * kPi / 180.0; }
inline double Rad2Deg(double r) { return r * 180.0 / kPi; }

}  // namespace ap
