// Coordinate conventions of tracker input and body output (serve, the C API, the web page) and the
// project frame (right-handed, +Y up, metres; a body at rest faces +Z, its left along +X):
//   openxr: right-handed, +Y up, -Z forward. A 180 degree turn about +Y: p -> (-x, y, -z),
//           q (w, x, y, z) -> (w, -x, y, -z) (the device frame turns with the world, so an
//           HMD with identity orientation looks along the project's +Z).
//   unity:  left-handed, +Y up, +Z forward, +X right. A mirror of X: p -> (-x, y, z),
//           q -> (w, x, -y, -z). (Equal to Unity -> OpenXR, p (x, y, -z) q (-x, -y, z, w),
//           followed by openxr above.)
//   smpl:   the project frame itself (no change).
// Each map is its own inverse, so the same functions take poses back out.
#pragma once

#include <string>

#include "core/rotation.h"

namespace ap {

enum class Coords { kOpenXr, kUnity, kSmpl };

// "openxr", "unity" or "smpl"; throws ap::Error otherwise.
Coords ParseCoords(const std::string& name);
const char* CoordsName(Coords c);

Vec3 ConvertPosition(Coords c, const Vec3& p);
Quat ConvertRotation(Coords c, const Quat& q);
Mat3 ConvertRotation(Coords c, const Mat3& R);

// Unity Euler angles in degrees, (x, y, z) as Transform.eulerAngles gives them, of a rotation
// in Unity's coordinates: Unity applies z, then x, then y about the fixed axes, R = Ry Rx Rz.
// Angles in (-180, 180], x in [-90, 90]. VRChat's /tracking/trackers/N/rotation takes these.
Vec3 UnityEulerDegrees(const Mat3& R_unity);

}  // namespace ap
