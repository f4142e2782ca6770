// Trackers from a take; see take_trackers.h.
#include "offline/take_trackers.h"

#include "io/bvh.h"
#include "offline/retarget.h"
#include "runtime/features.h"

namespace ap {

TrackingData TrackersFromMotion(const Motion& m, int n) {
  std::vector<Mat3> G;
  std::vector<Vec3> P;
  m.GlobalPose(&G, &P);
  const std::size_t J = m.skeleton.names.size();
  TrackingData d;
  d.num_trackers = n;
  d.frames.resize(m.num_frames);
  const std::vector<int>& joints = TrackerJoints(n);
  for (std::size_t f = 0; f < m.num_frames; ++f) {
    d.frames[f].time = static_cast<double>(f) / m.fps;
    for (int i = 0; i < n; ++i) {
      d.frames[f].trackers[i].rotation = Quat(G[f * J + joints[i]]);
      d.frames[f].trackers[i].position = P[f * J + joints[i]];
    }
  }
  return d;
}

TakeTrackers TrackersFromBvh(const std::string& path, const std::string& map, double fps_override,
                             int n) {
  BvhReadOptions o;
  o.fps_override = fps_override;
  const Motion src = ReadBvhMotion(path, o);
  const JointMap jm = map == "auto" ? JointMap::Detect(src.skeleton) : JointMap::Resolve(map);
  TakeTrackers t;
  t.body = Retarget(src, jm).motion;
  t.tracking = TrackersFromMotion(t.body, n);
  return t;
}

}  // namespace ap
