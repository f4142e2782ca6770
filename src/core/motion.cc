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
