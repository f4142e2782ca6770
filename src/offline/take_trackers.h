// A full-body take as tracker input: a BVH take retargeted to SMPL-22, and the head and wrist
// (and pelvis) world poses it implies, so a recorded take can be replayed through the runtime
// and the prediction compared with the take's own body.
#pragma once

#include <string>

#include "core/motion.h"
#include "runtime/tracking_csv.h"

namespace ap {

struct TakeTrackers {
  Motion body;            // SMPL-22, source frame rate
  TrackingData tracking;  // trackers at the source frame times
};

TakeTrackers TrackersFromBvh(const std::string& path, const std::string& map = "auto",
                             double fps_override = 0.0, int num_trackers = 3);
// The trackers of an SMPL-22 motion.
TrackingData TrackersFromMotion(const Motion& smpl, int num_trackers = 3);

}  // namespace ap
