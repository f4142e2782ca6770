// Batched rotation conversions and Euler-order parsing; see rotation.h.
#include "core/rotation.h"

#include <cctype>

namespace ap {

bool EulerOrder::Parse(const std::string& s, EulerOrder* out) {
  if (s.size() != 3) return false;
  EulerOrder o;
  bool seen[3] = {false, false, false};
  for (int n = 0; n < 3; ++n) {
    const int c = std::toupper(static_cast<unsigned char>(s[n]));
    if (c < 'X' || c > 'Z') return false;
    const int a = c - 'X';
    if (seen[a]) return false;
    seen[a] = true;
    o.axis[n] = a;
  }
  *out = o;
  return true;
}

std::string EulerOrder::Name() const {
  std::string s(3, 'X');
  for (int n = 0; n < 3; ++n) s[n] = static_cast<char>('X' + axis[n]);
  return s;
}

template <typename T>
void AxisAngleToMatrix(const T* aa, T* R, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    StoreMat3<T>(AxisAngleToMatrix<T>(Vec3T<T>(aa[3 * i], aa[3 * i + 1], aa[3 * i + 2])),
                 R + 9 * i);
}

template <typename T>
void MatrixToAxisAngle(const T* R, T* aa, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    Eigen::Map<Vec3T<T>>(aa + 3 * i) = MatrixToAxisAngle<T>(LoadMat3<T>(R + 9 * i));
}

template <typename T>
void MatrixToSixD(const T* R, T* sixd, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    Eigen::Map<Vec6T<T>>(sixd + 6 * i) = MatrixToSixD<T>(LoadMat3<T>(R + 9 * i));
}

template <typename T>
void SixDToMatrix(const T* sixd, T* R, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    StoreMat3<T>(SixDToMatrix<T>(Eigen::Map<const Vec6T<T>>(sixd + 6 * i)), R + 9 * i);
}

template <typename T>
void QuaternionToMatrix(const T* wxyz, T* R, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    const T* q = wxyz + 4 * i;
    StoreMat3<T>(QuaternionToMatrix<T>(QuatT<T>(q[0], q[1], q[2], q[3])), R + 9 * i);
  }
}

template <typename T>
void MatrixToQuaternion(const T* R, T* wxyz, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    const QuatT<T> q = MatrixToQuaternion<T>(LoadMat3<T>(R + 9 * i));
    T* o = wxyz + 4 * i;
    o[0] = q.w();
    o[1] = q.x();
    o[2] = q.y();
    o[3] = q.z();
  }
}

#define AP_INSTANTIATE(T)                                         \
  template void AxisAngleToMatrix<T>(const T*, T*, std::size_t);  \
  template void MatrixToAxisAngle<T>(const T*, T*, std::size_t);  \
  template void MatrixToSixD<T>(const T*, T*, std::size_t);       \
  template void SixDToMatrix<T>(const T*, T*, std::size_t);       \
  template void QuaternionToMatrix<T>(const T*, T*, std::size_t); \
  template void MatrixToQuaternion<T>(const T*, T*, std::size_t);
AP_INSTANTIATE(float)
AP_INSTANTIATE(double)
#undef AP_INSTANTIATE

}  // namespace ap
