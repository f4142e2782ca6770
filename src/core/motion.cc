// Motion helpers; see motion.h.
#include "core/motion.h"

namespace ap {

void Motion::GlobalPose(std::vector<Mat3>* global_rot, std::vector<Vec3>* global_pos) const {
  const std::size_t n = num_frames * skeleton.names.size();
  if (global_rot) global_rot->resize(n);
  if (global_pos) global_pos->resize(n);
  ForwardKinematicsWithTranslations(skeleton, rotations.data(), translations.data(), num_frames,
                                    global_rot ? global_rot->data() : nullptr,
                                    global_pos ? global_pos->data() : nullptr);
}

}  // namespace ap

#include <cmath>

#include "core/error.h"

namespace ap {

Motion Resample(const Motion& in, double fps) {
  if (!(fps > 0)) throw Error("Resample: target frame rate must be positive");
  if (!(in.fps > 0)) throw Error("Resample: source frame rate is not set");
  if (in.num_frames < 2 || std::abs(in.fps - fps) < 1e-9) return in;
  const std::size_t J = in.skeleton.names.size();
  const double duration = static_cast<double>(in.num_frames - 1) / in.fps;
  const std::size_t n = static_cast<std::size_t>(std::floor(duration * fps + 1e-9)) + 1;
  Motion out;
  out.skeleton = in.skeleton;
  out.fps = fps;
  out.num_frames = n;
  out.rotations.resize(n * J);
  out.translations.resize(n * J);
  for (std::size_t k = 0; k < n; ++k) {
    const double src = static_cast<double>(k) / fps * in.fps;
    std::size_t f0 = static_cast<std::size_t>(std::floor(src));
    if (f0 >= in.num_frames - 1) f0 = in.num_frames - 2;
    const double a = std::min(1.0, std::max(0.0, src - static_cast<double>(f0)));
    for (std::size_t j = 0; j < J; ++j) {
      const Quat q0(in.rotations[f0 * J + j]), q1(in.rotations[(f0 + 1) * J + j]);
      out.rotations[k * J + j] = Slerp(q0, q1, a).toRotationMatrix();
      out.translations[k * J + j] =
          (1 - a) * in.translations[f0 * J + j] + a * in.translations[(f0 + 1) * J + j];
    }
  }
  return out;
}

}  // namespace ap
