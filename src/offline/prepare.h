// Dataset preparation: BVH takes (retargeted to SMPL-22) or AMASS sequences, resampled to the
// model rate, turned into a prepared dataset file (offline/dataset.h). Parallel over files.
// Also the AMASS protocols (AMASS-P1 and the paper's 3-fold cross-dataset protocol) written in
// one run from the AMASS split lists.
#pragma once

#include <array>
#include <map>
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
  // AMASS protocols (PrepareAmassProtocols): the folder AMASS was unpacked in, the split-list
  // folder (splits/amass-protocol1), "amass" (both protocols), "amass-p1" or "amass-cross",
  // the folder the datasets go to, and whether missing listed files are skipped (else an error).
  std::string amass_root, splits, protocol = "amass", out_dir;
  bool allow_missing = false;
};

struct PrepareSummary {
  std::size_t takes = 0, frames = 0;
  double hours = 0, seconds = 0;
  std::vector<std::pair<std::string, std::string>> skipped;  // file, reason
};

// The files a run would read, in order (list order, or sorted when searching a folder).
std::vector<std::string> PrepareInputs(const PrepareOptions& options);
// Each BVH rig's joint frames (RigKey -> RetargetResult::offset), estimated once from up to
// kRigFrameTakes of its takes, evenly spread (EstimateRigOffsets): every take of a rig is then
// retargeted with the same frames. Unreadable files and rigs no map fits are left out.
using RigFrames = std::map<std::string, std::array<Mat3, 22>>;
inline constexpr std::size_t kRigFrameTakes = 32;
RigFrames EstimateRigFrames(const std::vector<std::string>& files, const PrepareOptions& options);
// Loads one input as an SMPL-22 motion at the model rate (retargeted when it is a BVH, with its
// rig's frames from `rigs` where they are there, else the take's own).
Motion LoadAsSmpl(const std::string& path, const PrepareOptions& options,
                  const RigFrames* rigs = nullptr);
PrepareSummary Prepare(const PrepareOptions& options);
std::string FormatSummary(const PrepareSummary& s);

// The AMASS subsets of the protocols, as AMASS unpacks them; newer AMASS releases name the
// folders BMLrub and HDM05, which are used when the old name is not there.
struct AmassSubset {
  std::string folder, alias, label;  // e.g. "BioMotionLab_NTroje", "BMLrub", "bmlrub"
};
const std::vector<AmassSubset>& AmassSubsets();

// One dataset of a protocol: its name (the file is OUT_DIR/NAME.apds) and its split-list
// entries (paths relative to the AMASS root, e.g. "CMU/142/142_19_poses.npz").
struct ProtocolSet {
  std::string name;
  std::vector<std::string> entries;
};

// The datasets of `protocol` from SPLITS/SUBSET/{train,test}_split.txt (PROTOCOLS.md):
//   amass-p1:    amass-p1-train (the three train lists), amass-p1-test (the three test lists);
//   amass-cross: for each subset S (cmu, bmlrub, hdm05), amass-cross-S-train (train and test
//                lists of the two other subsets) and amass-cross-S-test (both lists of S).
// "amass" gives both. Throws ap::Error for a missing list, an entry listed twice, or a train
// set that shares an entry with its test set.
std::vector<ProtocolSet> AmassProtocolSets(const std::string& splits, const std::string& protocol);

// A split-list entry under the AMASS root, the subset folder's alias used when only it exists.
std::string ResolveAmassEntry(const std::string& amass_root, const std::string& entry);

struct ProtocolSummary {
  struct Output {
    std::string path;
    PrepareSummary summary;
    std::map<std::string, std::size_t> takes_by_subset;  // written takes per subset folder
  };
  std::vector<Output> outputs;
  std::vector<std::string> not_written;  // sets with no readable sequence (--allow-missing)
  std::vector<std::pair<std::string, std::string>> failed;  // files that did not load, why
  std::size_t files = 0, missing = 0;  // distinct listed files; of them, not found
  double seconds = 0;
};

// Reads every listed file once (options.threads workers) and writes each dataset of
// options.protocol to options.out_dir; sequences are named by their split-list entry. Missing
// files are an error naming how many are missing per subset and the first few, unless
// options.allow_missing (then they are skipped and counted). Files that fail to load are
// skipped and listed, as in Prepare.
ProtocolSummary PrepareAmassProtocols(const PrepareOptions& options);
std::string FormatSummary(const ProtocolSummary& s);

}  // namespace ap
