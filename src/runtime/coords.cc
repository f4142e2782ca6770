// Coordinate conversions (see coords.h).
#include "runtime/coords.h"

#include "core/error.h"

namespace ap {

Coords ParseCoords(const std::string& name) {
  if (name == "openxr") return Coords::kOpenXr;
  if (name == "unity") return Coords::kUnity;
  if (name == "smpl") return Coords::kSmpl;
  throw Error("coordinates '" + name + "' unknown (openxr, unity or smpl)");
}

const char* CoordsName(Coords c) {
  switch (c) {
    case Coords::kOpenXr:
      return "openxr";
    case Coords::kUnity:
      return "unity";
    case Coords::kSmpl:
      break;
  }
  return "smpl";
}

namespace {
// The map as a diagonal matrix T: p' = T p, R' = T R T (T = T^-1).
Vec3 Diagonal(Coords c) {
  switch (c) {
    case Coords::kOpenXr:
      return Vec3(-1, 1, -1);
    case Coords::kUnity:
      return Vec3(-1, 1, 1);
    case Coords::kSmpl:
      break;
  }
  return Vec3(1, 1, 1);
}
}  // namespace

Vec3 ConvertPosition(Coords c, const Vec3& p) { return Diagonal(c).cwiseProduct(p); }

Quat ConvertRotation(Coords c, const Quat& q) {
  switch (c) {
    case Coords::kOpenXr:  // conjugation by a half turn about Y
      return Quat(q.w(), -q.x(), q.y(), -q.z());
    case Coords::kUnity:  // conjugation by the X mirror
      return Quat(q.w(), q.x(), -q.y(), -q.z());
    case Coords::kSmpl:
      break;
  }
  return q;
}

Mat3 ConvertRotation(Coords c, const Mat3& R) {
  const Vec3 d = Diagonal(c);
  return d.asDiagonal() * R * d.asDiagonal();
}

Vec3 UnityEulerDegrees(const Mat3& R) {
  EulerOrder yxz;
  yxz.axis[0] = 1;
  yxz.axis[1] = 0;
  yxz.axis[2] = 2;
  const Vec3 e = MatrixToEuler(R, yxz);  // (y, x, z)
  auto deg = [](double r) {
    double d = Rad2Deg(r);
    if (d <= -180.0) d += 360.0;
    return d == -0.0 ? 0.0 : d;
  };
  return Vec3(deg(e[1]), deg(e[0]), deg(e[2]));
}

}  // namespace ap
