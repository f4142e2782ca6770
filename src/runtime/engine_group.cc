// EngineGroup; see engine_group.h.
#include "runtime/engine_group.h"

#include <algorithm>
#include <string>

#include "core/error.h"
#include "runtime/network_model.h"

namespace ap {

int EngineGroup::CheckMaxUsers(int max_users) {
  if (max_users < 1 || max_users > kMaxUsers)
    throw Error("EngineGroup: max_users " + std::to_string(max_users) + " is not in 1.." +
                std::to_string(kMaxUsers));
  return max_users;
}

EngineGroup::EngineGroup(const PoseNetwork& net, int max_users, const EngineOptions& options)
    : net_(net), batch_(std::in_place, net, CheckMaxUsers(max_users)) {
  const std::size_t n = static_cast<std::size_t>(max_users);
  engines_.reserve(n);
  for (std::size_t u = 0; u < n; ++u) {
    auto model = std::make_unique<NetworkFrameModel>(*net_);
    models_.push_back(model.get());
    engines_.push_back(std::make_unique<PoseEngine>(std::move(model), options));
  }
  due_.resize(n);
  seen_.resize(n);
  streams_.resize(n);
  in_.resize(n);
  out_.resize(n);
  who_.resize(n);
  outputs_.resize(n * static_cast<std::size_t>(net_->output_dim()));
}

EngineGroup::EngineGroup(std::vector<std::unique_ptr<PoseEngine>> engines)
    : engines_(std::move(engines)) {
  CheckMaxUsers(static_cast<int>(engines_.size()));
  for (const auto& e : engines_)
    if (!e) throw Error("EngineGroup: a null engine");
  seen_.resize(engines_.size());
}

EngineGroup::~EngineGroup() = default;

void EngineGroup::CheckUser(int user) const {
  if (user < 0 || user >= max_users())
    throw Error("EngineGroup: user " + std::to_string(user) + " is not in 0.." +
                std::to_string(max_users() - 1));
}

const PoseEngine& EngineGroup::engine(int user) const {
  CheckUser(user);
  return *engines_[static_cast<std::size_t>(user)];
}

PoseEngine& EngineGroup::engine(int user) {
  CheckUser(user);
  return *engines_[static_cast<std::size_t>(user)];
}

void EngineGroup::Reset(int user) {
  CheckUser(user);
  engines_[static_cast<std::size_t>(user)]->Reset();
}

int EngineGroup::Push(const int* users, const TrackerFrame* frames, int n) {
  if (n < 0 || n > max_users())
    throw Error("EngineGroup::Push: " + std::to_string(n) + " frames, at most " +
                std::to_string(max_users()) + " (one per user)");
  if (n == 0) return 0;
  if (!users || !frames) throw Error("EngineGroup::Push: null users or frames");
  std::fill(seen_.begin(), seen_.end(), 0);
  for (int i = 0; i < n; ++i) {
    CheckUser(users[i]);
    char& s = seen_[static_cast<std::size_t>(users[i])];
    if (s) throw Error("EngineGroup::Push: user " + std::to_string(users[i]) + " is named twice");
    s = 1;
  }
  if (!batch_) {
    int total = 0;
    for (int i = 0; i < n; ++i)
      total += engines_[static_cast<std::size_t>(users[i])]->Push(frames[i]);
    return total;
  }
  // Everything before the network, per user; then round r runs the r-th due model frame of
  // every user that has one, all in one batched step, and finishes those frames.
  int rounds = 0, total = 0;
  for (int i = 0; i < n; ++i) {
    due_[static_cast<std::size_t>(i)] =
        engines_[static_cast<std::size_t>(users[i])]->BeginPush(frames[i]);
    rounds = std::max(rounds, due_[static_cast<std::size_t>(i)]);
    total += due_[static_cast<std::size_t>(i)];
  }
  const std::size_t dim = static_cast<std::size_t>(net_->output_dim());
  for (int r = 0; r < rounds; ++r) {
    int m = 0;
    for (int i = 0; i < n; ++i) {
      if (due_[static_cast<std::size_t>(i)] <= r) continue;
      const std::size_t u = static_cast<std::size_t>(users[i]), k = static_cast<std::size_t>(m);
      streams_[k] = &models_[u]->stream();
      in_[k] = engines_[u]->PendingFeatures(r);
      out_[k] = outputs_.data() + k * dim;
      who_[k] = users[i];
      ++m;
    }
    batch_->Push(streams_.data(), in_.data(), out_.data(), m);
    for (int k = 0; k < m; ++k)
      engines_[static_cast<std::size_t>(who_[static_cast<std::size_t>(k)])]->CompleteTick(
          r, out_[static_cast<std::size_t>(k)]);
  }
  return total;
}

}  // namespace ap
