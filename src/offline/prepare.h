// Dataset preparation: BVH takes (retargeted to SMPL-22) or AMASS sequences, resampled to the
// model rate, turned into a prepared dataset file (offline/dataset.h). Parallel over files.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "core/motion.h"

namespace ap {

struct PrepareOptions {
  std::string source = "bvh";      // "bvh" (any humanoid rig, retargeted) or "amass" (.npz)
  std::string root;                // folder the list's paths are relative to, or to search
  std::string list;                // optional split list (one relative path per line)
  std::vector<std::string> files;  // explicit files (used when root is empty)
  std::string out;
  double fps = 60.0;  // model rate
  // Frame-rate overrides for BVH headers that lie: "60" for every file, or "PATTERN=60" for
  // files whose path contains PATTERN (e.g. "salsa/=60" for the CMU subset).
  std::vector<std::string> fps_overrides;
  std::string map = "auto";  // joint map: auto, a built-in name, or a JSON file
  int num_trackers = 3;      // 4 adds the pelvis tracker
  int threads = 2;
  bool progress = true;
};

struct PrepareSummary {
  std::size_t takes = 0, frames = 0;
  double hours = 0, seconds = 0;
  std::vector<std::pair<std::string, std::string>> skipped;  // file, reason
};

// The files a run would read, in order (list order, or sorted when searching a folder).
std::vector<std::string> PrepareInputs(const PrepareOptions& options);
// Loads one input as an SMPL-22 motion at the model rate (retargeted when it is a BVH).
Motion LoadAsSmpl(const std::string& path, const PrepareOptions& options);
PrepareSummary Prepare(const PrepareOptions& options);
std::string FormatSummary(const PrepareSummary& s);

}  // namespace ap
