// AMASS .npz to Motion; see amass.h.
#include "io/amass.h"

#include <cmath>

#include "core/error.h"
#include "io/npy.h"

namespace ap {
namespace {

[[noreturn]] void Fail(const std::string& where, const std::string& what) {
  throw Error(where + ": " + what);
}

std::string BaseName(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::string JoinNames(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
  return s.empty() ? "none" : s;
}

// The SMPL-22 skeleton to use: options.skeleton, checked, or Smpl22().
const Skeleton& ChooseSkeleton(const AmassOptions& options, const std::string& path) {
  if (options.skeleton.names.empty()) return Smpl22();
  const Skeleton& s = options.skeleton;
  const std::string err = s.Validate();
  if (!err.empty()) Fail(path, "AmassOptions::skeleton: " + err);
  if (s.parents != Smpl22().parents)
    Fail(path, "AmassOptions::skeleton must be an SMPL-22 skeleton (22 joints, SMPL parents)");
  return s;
}

}  // namespace

Mat3 AmassZUpToYUp() { return AxisRotation(0, -kPi / 2); }

AmassSequence LoadAmass(const std::string& path, const AmassOptions& options) {
  if (BaseName(path) == "shape.npz")
    Fail(path, "not a motion: shape.npz holds only the body shape (betas, gender)");
  const Skeleton& skel = ChooseSkeleton(options, path);
  // Every member's header first: shapes are checked against each other (and each member's
  // data against its size, by NpzReader) before anything is inflated.
  NpzReader npz(path);
  const NpyArray* poses = npz.Header("poses");
  if (!poses)
    Fail(path, "not a motion: no 'poses' array (members: " + JoinNames(npz.names()) + ")");

  // poses: N x K (K >= 66, K % 3 == 0) or N x M x 3 (M >= 22).
  std::size_t n = 0, stride = 0;
  if (poses->ndim() == 2 && poses->shape[1] >= 66 && poses->shape[1] % 3 == 0) {
    n = poses->shape[0];
    stride = poses->shape[1];
  } else if (poses->ndim() == 3 && poses->shape[1] >= 22 && poses->shape[2] == 3) {
    n = poses->shape[0];
    stride = poses->shape[1] * 3;
  } else {
    Fail(poses->origin, "expected N x 156 (or N x 66 or more) axis-angle values, found shape " +
                            poses->shape_string());
  }
  const NpyArray* trans = npz.Header("trans");
  if (!trans) Fail(path, "not a motion: no 'trans' array");
  if (trans->ndim() != 2 || trans->shape[0] != n || trans->shape[1] != 3)
    Fail(trans->origin, "expected shape (" + std::to_string(n) + ", 3) to match poses, found " +
                            trans->shape_string());
  const char* fps_name = npz.Header("mocap_framerate") ? "mocap_framerate" : "mocap_frame_rate";
  const NpyArray* fps_header = npz.Header(fps_name);
  if (!fps_header) Fail(path, "no 'mocap_framerate'");
  if (fps_header->size() != 1)
    Fail(fps_header->origin, "expected a single value, found shape " + fps_header->shape_string());
  const NpyArray* betas = npz.Header("betas");
  const NpyArray* gender = npz.Header("gender");

  const std::vector<double> pose_values = npz.Read("poses").ToDoubles();
  const std::vector<double> trans_values = npz.Read("trans").ToDoubles();
  const double fps = npz.Read(fps_name).ToScalar();
  if (!std::isfinite(fps) || fps <= 0)
    Fail(fps_header->origin, "frame rate must be positive, found " + std::to_string(fps));

  AmassSequence seq;
  seq.source_fps = fps;
  if (betas) seq.betas = npz.Read("betas").ToDoubles();
  if (gender) seq.gender = npz.Read("gender").ToString();

  int step = options.frame_step;
  if (options.target_fps > 0) {
    if (!std::isfinite(options.target_fps)) Fail(path, "AmassOptions::target_fps is not finite");
    step = static_cast<int>(std::max(1.0, std::min(1e6, std::round(fps / options.target_fps))));
  }
  if (step < 1) Fail(path, "AmassOptions::frame_step must be at least 1");

  const std::size_t J = smpl::kNumJoints;
  const std::size_t us = static_cast<std::size_t>(step);
  Motion& m = seq.motion;
  m.skeleton = skel;
  m.fps = fps / step;
  m.num_frames = (n + us - 1) / us;
  m.rotations.resize(m.num_frames * J);
  m.translations.resize(m.num_frames * J);
  const Mat3 C = AmassZUpToYUp();
  const Vec3 j0 = skel.offsets[0];
  for (std::size_t f = 0; f < m.num_frames; ++f) {
    const std::size_t src = f * us;
    const double* p = pose_values.data() + src * stride;
    const double* t = trans_values.data() + src * 3;
    for (std::size_t k = 0; k < 3 * J; ++k)
      if (!std::isfinite(p[k]))
        Fail(poses->origin, "frame " + std::to_string(src) + " has a non-finite value");
    for (std::size_t k = 0; k < 3; ++k)
      if (!std::isfinite(t[k]))
        Fail(trans->origin, "frame " + std::to_string(src) + " has a non-finite value");
    Mat3* R = m.rotations.data() + f * J;
    Vec3* T = m.translations.data() + f * J;
    R[0] = C * AxisAngleToMatrix(Vec3(p[0], p[1], p[2]));
    T[0] = C * (Vec3(t[0], t[1], t[2]) + j0);
    for (std::size_t j = 1; j < J; ++j) {
      R[j] = AxisAngleToMatrix(Vec3(p[3 * j], p[3 * j + 1], p[3 * j + 2]));
      T[j] = skel.offsets[j];
    }
  }
  return seq;
}

bool IsAmassMotionFile(const std::string& path) {
  const std::string base = BaseName(path);
  if (base == "shape.npz" || base.size() < 4 || base.compare(base.size() - 4, 4, ".npz") != 0)
    return false;
  try {
    for (const std::string& name : ListNpz(path))
      if (name == "poses") return true;
  } catch (const Error&) {
  }
  return false;
}

}  // namespace ap
