// Motion export helpers; see export.h.
#include "io/export.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/rotation.h"
#include "io/amass.h"
#include "io/bvh.h"

namespace ap {

bool IsSmpl22Skeleton(const Skeleton& skeleton) {
  return skeleton.size() == smpl::kNumJoints && skeleton.parents == Smpl22().parents &&
         skeleton.offsets.size() == skeleton.names.size();
}

void CheckMotion(const Motion& m, const std::string& what) {
  const std::string err = m.skeleton.Validate();
  if (!err.empty()) throw Error(what + ": " + err);
  if (!(m.fps > 0) || !std::isfinite(m.fps))
    throw Error(what + ": frame rate must be positive, found " + std::to_string(m.fps));
  if (m.num_frames == 0) throw Error(what + ": the motion has no frames");
  const std::size_t J = m.skeleton.names.size();
  if (m.rotations.size() != m.num_frames * J || m.translations.size() != m.num_frames * J)
    throw Error(what + ": " + std::to_string(m.num_frames) + " frames of " + std::to_string(J) +
                " joints need " + std::to_string(m.num_frames * J) +
                " rotations and translations, found " + std::to_string(m.rotations.size()) +
                " and " + std::to_string(m.translations.size()));
  for (std::size_t j = 0; j < J; ++j)
    if (!m.skeleton.offsets[j].allFinite())
      throw Error(what + ": joint '" + m.skeleton.names[j] + "' has a non-finite offset");
  for (std::size_t i = 0; i < m.rotations.size(); ++i)
    if (!m.rotations[i].allFinite() || !m.translations[i].allFinite())
      throw Error(what + ": frame " + std::to_string(i / J) + ", joint '" +
                  m.skeleton.names[i % J] + "' has a non-finite value");
}

double WholeFrameRate(double fps) {
  const double whole = std::round(fps);
  return std::abs(fps - whole) <= 1e-4 * whole ? whole : fps;
}

NpzArchive MotionToAmass(const Motion& m, const AmassExportOptions& o) {
  CheckMotion(m, "AMASS export");
  if (!IsSmpl22Skeleton(m.skeleton))
    throw Error(
        "AMASS export: the motion must be on the SMPL-22 skeleton (22 joints, SMPL "
        "parents), found " +
        std::to_string(m.skeleton.size()) + " joints");
  if (o.pose_columns != 66 && o.pose_columns != 72 && o.pose_columns != 156)
    throw Error("AMASS export: pose_columns must be 66, 72 or 156, found " +
                std::to_string(o.pose_columns));
  if (o.num_betas < 0 || o.num_betas > 1000)
    throw Error("AMASS export: num_betas must be in 0..1000");
  const std::size_t N = m.num_frames, J = smpl::kNumJoints;
  const std::size_t cols = static_cast<std::size_t>(o.pose_columns);
  const Mat3 Ct = AmassZUpToYUp().transpose();
  const Vec3 j0 = m.skeleton.offsets[0];
  std::vector<double> poses(N * cols, 0.0), trans(N * 3);
  for (std::size_t f = 0; f < N; ++f) {
    const Mat3* R = m.rotations.data() + f * J;
    double* p = poses.data() + f * cols;
    const Vec3 root = MatrixToAxisAngle(Mat3(Ct * R[0]));
    for (int k = 0; k < 3; ++k) p[k] = root[k];
    for (std::size_t j = 1; j < J; ++j) {
      const Vec3 aa = MatrixToAxisAngle(R[j]);
      for (int k = 0; k < 3; ++k) p[3 * j + k] = aa[k];
    }
    const Vec3 t = Ct * m.translations[f * J] - j0;
    for (int k = 0; k < 3; ++k) trans[f * 3 + k] = t[k];
  }
  NpzArchive npz;
  npz["poses"] = NpyArray::FromDoubles({N, cols}, poses);
  npz["trans"] = NpyArray::FromDoubles({N, 3}, trans);
  npz["betas"] = NpyArray::FromDoubles({static_cast<std::size_t>(o.num_betas)},
                                       std::vector<double>(static_cast<std::size_t>(o.num_betas)));
  npz["gender"] = NpyArray::FromUnicode(o.gender);
  npz["mocap_framerate"] = NpyArray::FromDoubles({}, {WholeFrameRate(m.fps)});
  return npz;
}

void WriteAmassNpz(const std::string& path, const Motion& smpl_motion,
                   const AmassExportOptions& options) {
  NpzArchive npz;
  try {
    npz = MotionToAmass(smpl_motion, options);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteNpz(path, npz, /*compress=*/true);
}

std::string Base64(const std::string& bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(bytes[i]) << 16) |
                       (static_cast<unsigned char>(bytes[i + 1]) << 8) |
                       static_cast<unsigned char>(bytes[i + 2]);
    for (int k = 3; k >= 0; --k) out.push_back(kAlphabet[(v >> (6 * k)) & 63]);
  }
  if (i < bytes.size()) {
    unsigned v = static_cast<unsigned char>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<unsigned char>(bytes[i + 1]) << 8;
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(i + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=');
    out.push_back('=');
  }
  return out;
}

std::string FileExtension(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  const std::size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

bool ReorderToSmpl22(const Motion& m, Motion* out) {
  const Skeleton& smpl = Smpl22();
  const Skeleton& s = m.skeleton;
  if (s.size() != smpl::kNumJoints || !s.Validate().empty()) return false;
  std::vector<int> from(smpl::kNumJoints);  // SMPL index -> index in m
  for (int j = 0; j < smpl::kNumJoints; ++j) {
    from[j] = s.Find(smpl.names[j]);
    if (from[j] < 0) return false;
  }
  for (int j = 1; j < smpl::kNumJoints; ++j)
    if (s.parents[from[j]] != from[smpl.parents[j]]) return false;
  const std::size_t J = smpl::kNumJoints;
  if (m.rotations.size() != m.num_frames * J || m.translations.size() != m.num_frames * J)
    return false;
  Motion r;
  r.fps = m.fps;
  r.num_frames = m.num_frames;
  r.skeleton.names = smpl.names;
  r.skeleton.parents = smpl.parents;
  r.skeleton.offsets.resize(J);
  for (std::size_t j = 0; j < J; ++j) r.skeleton.offsets[j] = s.offsets[from[j]];
  r.rotations.resize(m.rotations.size());
  r.translations.resize(m.translations.size());
  for (std::size_t f = 0; f < m.num_frames; ++f)
    for (std::size_t j = 0; j < J; ++j) {
      r.rotations[f * J + j] = m.rotations[f * J + from[j]];
      r.translations[f * J + j] = m.translations[f * J + from[j]];
    }
  *out = std::move(r);
  return true;
}

Motion ReadMotionFile(const std::string& path, double fps_override, double bvh_scale) {
  const std::string ext = FileExtension(path);
  if (ext == ".bvh") {
    BvhReadOptions o;
    o.fps_override = fps_override;
    o.scale = bvh_scale > 0 ? bvh_scale : 1.0;
    BvhFile bvh = ReadBvh(path, o);
    // Without a scale, the unit that makes the body about 1.7 m.
    const double s = bvh_scale > 0 ? 1.0 : GuessBvhUnit(bvh).metres;
    Motion m = std::move(bvh.motion);
    if (s != 1.0) {
      for (Vec3& v : m.skeleton.offsets) v *= s;
      for (Vec3& v : m.translations) v *= s;
    }
    ReorderToSmpl22(m, &m);
    return m;
  }
  if (ext == ".npz") {
    AmassOptions o;
    o.target_fps = fps_override;
    return LoadAmass(path, o).motion;
  }
  throw Error(path + ": unknown motion file type '" + ext + "' (want .bvh or an AMASS .npz)");
}

}  // namespace ap
