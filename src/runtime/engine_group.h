// Many users' pose engines on one network, for a server that animates many people: each user
// has its own PoseEngine (resampling, lost tracking, filter, FK, IK, all independent), and the
// network steps of every user with a model frame due run together, one matrix product per layer
// (PoseNetwork::StreamBatch). Each user's bodies are those of a PoseEngine of its own.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "runtime/network.h"
#include "runtime/pose_engine.h"

namespace ap {

class NetworkFrameModel;

class EngineGroup {
 public:
  static constexpr int kMaxUsers = 1 << 16;
  // Throws ap::Error for max_users outside 1..kMaxUsers; returns it.
  static int CheckMaxUsers(int max_users);
  // Throws ap::Error for max_users outside 1..kMaxUsers or options a PoseEngine refuses.
  EngineGroup(const PoseNetwork& net, int max_users, const EngineOptions& options = {});
  // Users on engines of any model (a baseline, a test's model): the same interface, each user
  // pushed on its own (no batching). Throws ap::Error for no engines, more than kMaxUsers or a
  // null one.
  explicit EngineGroup(std::vector<std::unique_ptr<PoseEngine>> engines);
  ~EngineGroup();
  int max_users() const { return static_cast<int>(engines_.size()); }
  int num_trackers() const { return engines_.front()->num_trackers(); }
  // Pushes frames[i] for user users[i], for i < n: distinct users in 0..max_users() - 1, any
  // subset (a user who sends nothing this call just waits). Returns the model frames produced
  // in all; each user's are in engine(user).produced(). Throws ap::Error, pushing nothing, for a
  // user out of range or named twice.
  int Push(const int* users, const TrackerFrame* frames, int n);
  const PoseEngine& engine(int user) const;
  // For a user's calibration and T-pose capture (PoseEngine::SetCalibration,
  // BeginTPoseCapture); frames go through Push, so that they are batched.
  PoseEngine& engine(int user);
  // The user left (or starts over): its next frame starts a new stream.
  void Reset(int user);

 private:
  void CheckUser(int user) const;
  std::optional<PoseNetwork> net_;  // unset: the engines are pushed one by one
  std::vector<std::unique_ptr<PoseEngine>> engines_;
  std::vector<NetworkFrameModel*> models_;
  std::optional<PoseNetwork::StreamBatch> batch_;
  // Per-call buffers, sized once.
  std::vector<int> due_;
  std::vector<char> seen_;
  std::vector<PoseNetwork::Stream*> streams_;
  std::vector<const float*> in_;
  std::vector<float*> out_;
  std::vector<float> outputs_;
  std::vector<int> who_;
};

}  // namespace ap
