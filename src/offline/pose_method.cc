// The pose methods; see pose_method.h.
#include "offline/pose_method.h"

#include <cstdio>
#include <filesystem>

#include "core/error.h"
#include "runtime/kernels.h"
#include "runtime/network_model.h"
#include "runtime/procedural_pose.h"

namespace ap {

namespace {
constexpr MethodKind kKinds[] = {MethodKind::kNetwork, MethodKind::kIkOnly, MethodKind::kKnn};
}  // namespace

const char* MethodName(MethodKind kind) {
  switch (kind) {
    case MethodKind::kNetwork:
      return "network";
    case MethodKind::kIkOnly:
      return "ik-only";
    case MethodKind::kKnn:
      return "knn";
  }
  return "?";
}

bool ParseMethod(const std::string& name, MethodKind* kind) {
  for (MethodKind k : kKinds)
    if (name == MethodName(k)) {
      *kind = k;
      return true;
    }
  return false;
}

std::vector<std::string> MethodNames() {
  std::vector<std::string> names;
  for (MethodKind k : kKinds) names.push_back(MethodName(k));
  return names;
}

PoseMethod MakePoseMethod(const MethodOptions& o) {
  PoseMethod m;
  m.kind = o.kind;
  m.label = MethodName(o.kind);
  char line[512];
  switch (o.kind) {
    case MethodKind::kNetwork: {
      if (o.model.empty()) throw Error("the network method needs a weights file");
      if (!std::filesystem::exists(o.model))
        throw Error(o.model + ": no such weights file (train one: avatarposer train)");
      auto net = std::make_shared<const PoseNetwork>(PoseNetwork::Load(o.model, o.load));
      std::snprintf(line, sizeof line, "network: %s, %s products (%s kernels)", o.model.c_str(),
                    kernels::PrecisionName(net->precision()), kernels::IsaName(net->isa()));
      m.label = o.model;
      m.network = net;
      m.make = [net] { return std::make_unique<NetworkFrameModel>(*net); };
      break;
    }
    case MethodKind::kIkOnly:
      std::snprintf(line, sizeof line, "ik-only: the procedural IK baseline (no model)");
      m.make = [] { return std::make_unique<ProceduralPoseModel>(); };
      break;
    case MethodKind::kKnn: {
      if (o.knn_data.empty())
        throw Error("the knn method needs a training set (e.g. TRAIN.apds#train)");
      auto db = KnnDatabase::Load(o.knn_data, o.knn_stride);
      const KnnOptions knn = o.knn;
      KnnPoseModel check(db, knn);  // bad options fail here, not in the workers
      std::snprintf(line, sizeof line,
                    "KNN database: %zu entries from %s (every %d-th frame), k = %d", db->size(),
                    o.knn_data.c_str(), o.knn_stride, knn.k);
      m.make = [db, knn] { return std::make_unique<KnnPoseModel>(db, knn); };
      break;
    }
  }
  m.description = line;
  m.num_trackers = m.make()->num_trackers();
  return m;
}

std::unique_ptr<PoseEngine> MakeEngine(const PoseMethod& method, const EngineOptions& options) {
  if (method.kind == MethodKind::kIkOnly) return MakeProceduralEngine(options);
  return std::make_unique<PoseEngine>(method.make(), options);
}

std::unique_ptr<EngineGroup> MakeEngineGroup(const PoseMethod& method, int max_users,
                                             const EngineOptions& options) {
  if (method.network) return std::make_unique<EngineGroup>(*method.network, max_users, options);
  std::vector<std::unique_ptr<PoseEngine>> engines;
  for (int u = 0; u < EngineGroup::CheckMaxUsers(max_users); ++u)
    engines.push_back(MakeEngine(method, options));
  return std::make_unique<EngineGroup>(std::move(engines));
}

}  // namespace ap
