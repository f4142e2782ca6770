// A stand-in per-frame model for serve's tests while no trained weights exist: it predicts
// SMPL's rest pose with the elbows bent a little (IK then puts the wrists on the trackers).
#pragma once

#include <memory>

#include "runtime/pose_engine.h"

namespace ap::serve {

class RestPoseModel : public FrameModel {
 public:
  explicit RestPoseModel(int num_trackers = 3) : num_trackers_(num_trackers) {}
  int num_trackers() const override { return num_trackers_; }
  void Reset() override {}
  void Push(const float* features, float* out132) override;

 private:
  int num_trackers_;
};

std::unique_ptr<PoseEngine> MakeStandInEngine(const EngineOptions& options = {});

}  // namespace ap::serve
