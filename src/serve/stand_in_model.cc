// The rest-pose stand-in model (see stand_in_model.h).
#include "serve/stand_in_model.h"

#include "runtime/features.h"

namespace ap::serve {

void RestPoseModel::Push(const float* /*features*/, float* out132) {
  std::array<Mat3, 22> local;
  local.fill(Mat3::Identity());
  local[18] = AxisRotation(1, -0.5);  // elbows bent a little, so IK has a bend direction
  local[19] = AxisRotation(1, 0.5);
  PoseTargets(local.data(), out132);
}

std::unique_ptr<PoseEngine> MakeStandInEngine(const EngineOptions& options) {
  return std::make_unique<PoseEngine>(std::make_unique<RestPoseModel>(), options);
}

}  // namespace ap::serve
