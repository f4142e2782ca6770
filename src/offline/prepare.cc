// Dataset preparation; see prepare.h.
#include "offline/prepare.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "io/amass.h"
#include "io/bvh.h"
#include "offline/dataset.h"
#include "offline/retarget.h"

namespace ap {

namespace fs = std::filesystem;

namespace {
// The entries of a split list: one path per line; blank lines and '#' comments are skipped.
std::vector<std::string> ReadSplitList(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open split list");
  std::vector<std::string> entries;
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    entries.push_back(line);
  }
  return entries;
}
}  // namespace

std::vector<std::string> PrepareInputs(const PrepareOptions& o) {
  if (o.source != "bvh" && o.source != "amass")
    throw Error("prepare: --source must be 'bvh' or 'amass', not '" + o.source + "'");
  std::vector<std::string> files;
  if (!o.list.empty()) {
    for (const std::string& entry : ReadSplitList(o.list))
      files.push_back(o.root.empty() ? entry : (fs::path(o.root) / entry).string());
  } else if (!o.root.empty()) {
    if (!fs::is_directory(o.root)) throw Error(o.root + ": not a folder");
    const std::string ext = o.source == "bvh" ? ".bvh" : ".npz";
    for (const auto& e : fs::recursive_directory_iterator(o.root))
      if (e.is_regular_file() && e.path().extension() == ext) files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
  }
  files.insert(files.end(), o.files.begin(), o.files.end());
  if (files.empty()) throw Error("prepare: no input files (give --root, --list or files)");
  return files;
}

namespace {
double FpsOverrideFor(const std::string& path, const std::vector<std::string>& overrides) {
  double fps = 0;
  for (const std::string& o : overrides) {
    const auto eq = o.find('=');
    const std::string pattern = eq == std::string::npos ? "" : o.substr(0, eq);
    const std::string value = eq == std::string::npos ? o : o.substr(eq + 1);
    double v = 0;
    try {
      v = std::stod(value);
    } catch (const std::exception&) {
      v = 0;
    }
    if (!(v > 0)) throw Error("prepare: bad --fps-override '" + o + "' (want FPS or PATTERN=FPS)");
    if (pattern.empty() || path.find(pattern) != std::string::npos) fps = v;
  }
  return fps;
}
}  // namespace

namespace {
Motion ReadBvhFor(const std::string& path, const PrepareOptions& o) {
  BvhReadOptions bo;
  bo.fps_override = FpsOverrideFor(path, o.fps_overrides);
  return ReadBvhMotion(path, bo);
}

JointMap MapFor(const Skeleton& skeleton, const PrepareOptions& o) {
  return o.map == "auto" ? JointMap::Detect(skeleton) : JointMap::Resolve(o.map);
}
}  // namespace

RigFrames EstimateRigFrames(const std::vector<std::string>& files, const PrepareOptions& o) {
  std::map<std::string, std::vector<std::size_t>> by_rig;
  for (std::size_t i = 0; i < files.size(); ++i) {
    try {
      by_rig[RigKey(ReadBvhFor(files[i], o).skeleton)].push_back(i);
    } catch (const std::exception&) {
      // A file that cannot be read is reported, and skipped, when the takes are loaded.
    }
  }
  RigFrames rigs;
  for (const auto& [key, members] : by_rig) {
    const std::size_t n = std::min(members.size(), kRigFrameTakes);
    std::vector<Motion> takes;
    for (std::size_t t = 0; t < n; ++t)  // evenly spread over the rig's takes
      takes.push_back(ReadBvhFor(files[members[t * members.size() / n]], o));
    try {
      rigs[key] = EstimateRigOffsets(takes, MapFor(takes[0].skeleton, o));
    } catch (const std::exception&) {
      // No map fits this rig: each of its takes is skipped with the reason when loaded.
    }
  }
  return rigs;
}

Motion LoadAsSmpl(const std::string& path, const PrepareOptions& o, const RigFrames* rigs) {
  Motion smpl;
  if (o.source == "amass") {
    smpl = LoadAmass(path).motion;
  } else {
    const Motion src = ReadBvhFor(path, o);
    RetargetOptions ro;
    if (rigs) {
      const auto it = rigs->find(RigKey(src.skeleton));
      if (it != rigs->end()) ro.rig_offsets = &it->second;
    }
    smpl = Retarget(src, MapFor(src.skeleton, o), ro).motion;
  }
  return Resample(smpl, o.fps);
}

namespace {
void CheckTrackers(const PrepareOptions& o) {
  if (o.num_trackers != 3 && o.num_trackers != 4) throw Error("prepare: --trackers must be 3 or 4");
}

// Reads files[i] as the sequence names[i] into (*seqs)[i] on o.threads workers, with a progress
// bar; a file that fails leaves its message in (*errors)[i].
void LoadSequences(const std::vector<std::string>& files, const std::vector<std::string>& names,
                   const PrepareOptions& o, std::vector<SequenceArrays>* seqs,
                   std::vector<std::string>* errors) {
  const RigFrames rigs = o.source == "bvh" ? EstimateRigFrames(files, o) : RigFrames();
  seqs->assign(files.size(), SequenceArrays());
  errors->assign(files.size(), std::string());
  std::atomic<std::size_t> next{0}, done{0};
  auto worker = [&] {
    for (std::size_t i; (i = next++) < files.size();) {
      try {
        if (o.source == "amass" && !IsAmassMotionFile(files[i]))
          throw Error("not an AMASS motion file (no 'poses', or shape.npz)");
        const Motion m = LoadAsSmpl(files[i], o, &rigs);
        if (m.num_frames < 2) throw Error("fewer than 2 frames");
        (*seqs)[i] = MakeSequence(m, names[i], o.num_trackers);
      } catch (const std::exception& e) {
        (*errors)[i] = e.what();
      }
      ++done;
    }
  };
  const int n_threads = std::max(1, std::min<int>(o.threads, static_cast<int>(files.size())));
  std::vector<std::thread> pool;
  for (int t = 0; t < n_threads; ++t) pool.emplace_back(worker);
  while (o.progress && done < files.size()) {
    const std::size_t d = done;
    const int width = 30, filled = static_cast<int>(width * d / files.size());
    std::fprintf(stderr, "\rprepare [%s%s] %zu/%zu files", std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), d, files.size());
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  for (auto& t : pool) t.join();
  if (o.progress) std::fprintf(stderr, "\rprepare: read %zu files%30s\n", files.size(), "");
}

void WriteSequences(const std::string& path, const PrepareOptions& o,
                    const std::string& description, const std::vector<SequenceArrays>& seqs) {
  DatasetInfo info;
  info.fps = o.fps;
  info.num_trackers = o.num_trackers;
  info.description = description;
  WriteDataset(path, info, seqs);  // a missing folder is an error (core/atomic_file.h)
}

double Hours(std::size_t frames, double fps) { return static_cast<double>(frames) / fps / 3600.0; }
}  // namespace

PrepareSummary Prepare(const PrepareOptions& o) {
  if (o.out.empty()) throw Error("prepare: --out is required");
  CheckTrackers(o);
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<std::string> files = PrepareInputs(o);
  std::vector<std::string> names = files;
  if (!o.root.empty())
    for (std::string& name : names) name = fs::relative(name, o.root).string();
  std::vector<SequenceArrays> seqs;
  std::vector<std::string> errors;
  LoadSequences(files, names, o, &seqs, &errors);

  PrepareSummary s;
  std::vector<SequenceArrays> kept;
  for (std::size_t i = 0; i < files.size(); ++i) {
    if (!errors[i].empty()) {
      s.skipped.emplace_back(files[i], errors[i]);
      continue;
    }
    s.frames += seqs[i].frames;
    kept.push_back(std::move(seqs[i]));
  }
  s.takes = kept.size();
  s.hours = Hours(s.frames, o.fps);
  if (kept.empty())
    throw Error("prepare: every input failed; first: " + s.skipped[0].first + ": " +
                s.skipped[0].second);
  std::ostringstream d;
  d << "source=" << o.source << " root=" << o.root << " list=" << o.list << " map=" << o.map;
  WriteSequences(o.out, o, d.str(), kept);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return s;
}

std::string FormatSummary(const PrepareSummary& s) {
  std::ostringstream o;
  char buf[160];
  std::snprintf(buf, sizeof buf, "%zu takes, %zu frames, %.2f hours, %zu skipped, %.1f s\n",
                s.takes, s.frames, s.hours, s.skipped.size(), s.seconds);
  o << buf;
  for (const auto& [file, why] : s.skipped) o << "  skipped " << file << ": " << why << "\n";
  return o.str();
}

const std::vector<AmassSubset>& AmassSubsets() {
  static const std::vector<AmassSubset> subsets = {{"CMU", "", "cmu"},
                                                   {"BioMotionLab_NTroje", "BMLrub", "bmlrub"},
                                                   {"MPI_HDM05", "HDM05", "hdm05"}};
  return subsets;
}

namespace {
// The subset folder an entry starts with ("CMU/142/x.npz" -> "CMU").
std::string SubsetOf(const std::string& entry) { return entry.substr(0, entry.find('/')); }

void Append(std::vector<std::string>* to, const std::vector<std::string>& from) {
  to->insert(to->end(), from.begin(), from.end());
}
}  // namespace

std::vector<ProtocolSet> AmassProtocolSets(const std::string& splits, const std::string& protocol) {
  if (protocol != "amass" && protocol != "amass-p1" && protocol != "amass-cross")
    throw Error("prepare: --protocol must be amass, amass-p1 or amass-cross, not '" + protocol +
                "'");
  if (!fs::is_directory(splits))
    throw Error(splits +
                ": not a folder (--splits: the AMASS split lists, SUBSET/train_split.txt and "
                "SUBSET/test_split.txt, e.g. ../shared/data/splits/amass-protocol1)");
  const std::vector<AmassSubset>& subsets = AmassSubsets();
  std::vector<std::vector<std::string>> train(subsets.size()), test(subsets.size());
  std::map<std::string, std::string> listed_in;  // entry -> the list it came from
  for (std::size_t k = 0; k < subsets.size(); ++k)
    for (const std::string part : {"train", "test"}) {
      const std::string list =
          (fs::path(splits) / subsets[k].folder / (part + "_split.txt")).string();
      std::vector<std::string>& entries = part == "train" ? train[k] : test[k];
      entries = ReadSplitList(list);
      if (entries.empty()) throw Error(list + ": empty split list");
      for (const std::string& e : entries)
        if (const auto [it, fresh] = listed_in.emplace(e, list); !fresh)
          throw Error("prepare: split lists: '" + e + "' is listed in " + it->second +
                      (it->second == list ? " twice" : " and in " + list));
    }
  std::vector<ProtocolSet> sets;
  if (protocol != "amass-cross") {
    ProtocolSet tr{"amass-p1-train", {}}, te{"amass-p1-test", {}};
    for (std::size_t k = 0; k < subsets.size(); ++k) {
      Append(&tr.entries, train[k]);
      Append(&te.entries, test[k]);
    }
    sets.push_back(std::move(tr));
    sets.push_back(std::move(te));
  }
  if (protocol != "amass-p1")
    for (std::size_t held_out = 0; held_out < subsets.size(); ++held_out) {
      const std::string fold = "amass-cross-" + subsets[held_out].label;
      ProtocolSet tr{fold + "-train", {}}, te{fold + "-test", {}};
      for (std::size_t k = 0; k < subsets.size(); ++k) {
        ProtocolSet& to = k == held_out ? te : tr;
        Append(&to.entries, train[k]);
        Append(&to.entries, test[k]);
      }
      sets.push_back(std::move(tr));
      sets.push_back(std::move(te));
    }
  return sets;
}

namespace {
// A subset's folder under the AMASS root: its own name, or its alias when only that exists.
fs::path SubsetFolder(const std::string& amass_root, const std::string& subset) {
  const fs::path root(amass_root);
  for (const AmassSubset& s : AmassSubsets())
    if (subset == s.folder && !s.alias.empty() && !fs::is_directory(root / s.folder) &&
        fs::is_directory(root / s.alias))
      return root / s.alias;
  return root / subset;
}
}  // namespace

std::string ResolveAmassEntry(const std::string& amass_root, const std::string& entry) {
  const std::size_t slash = entry.find('/');
  if (slash == std::string::npos) return (fs::path(amass_root) / entry).string();
  return (SubsetFolder(amass_root, entry.substr(0, slash)) / entry.substr(slash + 1)).string();
}

namespace {
// The error for listed files that are not under the AMASS root: how many per subset, whether
// the subset's folder exists, the first few paths.
std::string MissingMessage(const std::string& root, const std::vector<std::string>& entries,
                           const std::vector<std::string>& missing) {
  std::map<std::string, std::pair<std::size_t, std::size_t>> count;  // subset -> missing, listed
  for (const std::string& e : entries) ++count[SubsetOf(e)].second;
  for (const std::string& e : missing) ++count[SubsetOf(e)].first;
  std::ostringstream m;
  m << "prepare: " << missing.size() << " of " << entries.size()
    << " listed AMASS files are missing under '" << root << "' (";
  bool first = true;
  for (const auto& [subset, n] : count) {
    if (n.first == 0) continue;
    m << (first ? "" : "; ") << subset << ": " << n.first << " of " << n.second;
    first = false;
    if (!fs::is_directory(SubsetFolder(root, subset))) {
      m << ", no folder " << subset << "/";
      for (const AmassSubset& s : AmassSubsets())
        if (s.folder == subset && !s.alias.empty()) m << " or " << s.alias << "/";
    }
  }
  m << "); first missing:";
  for (std::size_t i = 0; i < missing.size() && i < 5; ++i)
    m << (i ? ", " : " ") << ResolveAmassEntry(root, missing[i]);
  m << ". --amass-root must be the folder holding the subsets as AMASS unpacks them (CMU/, "
       "BioMotionLab_NTroje/ or BMLrub/, MPI_HDM05/ or HDM05/); --allow-missing skips missing "
       "files";
  return m.str();
}
}  // namespace

ProtocolSummary PrepareAmassProtocols(const PrepareOptions& options) {
  PrepareOptions o = options;
  o.source = "amass";
  if (o.amass_root.empty()) throw Error("prepare: --amass-root is required");
  if (o.splits.empty())
    throw Error("prepare: --splits is required (e.g. ../shared/data/splits/amass-protocol1)");
  if (o.out_dir.empty()) throw Error("prepare: --out-dir is required");
  CheckTrackers(o);
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);  // the folder asked for by name
  if (ec) throw Error("prepare: cannot create --out-dir " + o.out_dir + ": " + ec.message());
  if (!fs::is_directory(o.amass_root))
    throw Error("prepare: AMASS root '" + o.amass_root +
                "' is not a folder (--amass-root: the folder holding CMU/, "
                "BioMotionLab_NTroje/, MPI_HDM05/)");
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<ProtocolSet> sets = AmassProtocolSets(o.splits, o.protocol);

  // Every distinct entry once, in first-listed order; the ones found are read.
  constexpr std::size_t kMissing = static_cast<std::size_t>(-1);
  std::vector<std::string> entries, missing, files, names;
  std::map<std::string, std::size_t> slot;  // entry -> index into files, or kMissing
  for (const ProtocolSet& set : sets)
    for (const std::string& e : set.entries) {
      if (slot.count(e)) continue;
      entries.push_back(e);
      const std::string path = ResolveAmassEntry(o.amass_root, e);
      if (fs::is_regular_file(path)) {
        slot[e] = files.size();
        files.push_back(path);
        names.push_back(e);
      } else {
        slot[e] = kMissing;
        missing.push_back(e);
      }
    }
  if (!missing.empty() && !o.allow_missing)
    throw Error(MissingMessage(o.amass_root, entries, missing));
  std::vector<SequenceArrays> seqs;
  std::vector<std::string> errors;
  if (!files.empty()) LoadSequences(files, names, o, &seqs, &errors);

  ProtocolSummary summary;
  summary.files = entries.size();
  summary.missing = missing.size();
  for (std::size_t i = 0; i < files.size(); ++i)
    if (!errors[i].empty()) summary.failed.emplace_back(files[i], errors[i]);
  for (const ProtocolSet& set : sets) {
    ProtocolSummary::Output out;
    out.path = (fs::path(o.out_dir) / (set.name + ".apds")).string();
    // The set's sequences are moved out of `seqs` for the write and back after it: sets
    // share sequences, and none is copied.
    std::vector<SequenceArrays> kept;
    std::vector<std::size_t> taken;
    for (const std::string& e : set.entries) {
      const std::size_t i = slot.at(e);
      if (i == kMissing) {
        out.summary.skipped.emplace_back(e, "missing");
      } else if (!errors[i].empty()) {
        out.summary.skipped.emplace_back(files[i], errors[i]);
      } else {
        out.summary.frames += seqs[i].frames;
        ++out.takes_by_subset[SubsetOf(e)];
        kept.push_back(std::move(seqs[i]));
        taken.push_back(i);
      }
    }
    out.summary.takes = kept.size();
    out.summary.hours = Hours(out.summary.frames, o.fps);
    if (kept.empty()) {
      summary.not_written.push_back(out.path);
      continue;
    }
    const auto w0 = std::chrono::steady_clock::now();
    std::ostringstream d;
    d << "source=amass protocol=" << o.protocol << " set=" << set.name << " root=" << o.amass_root
      << " splits=" << o.splits;
    WriteSequences(out.path, o, d.str(), kept);
    out.summary.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    for (std::size_t k = 0; k < kept.size(); ++k) seqs[taken[k]] = std::move(kept[k]);
    summary.outputs.push_back(std::move(out));
  }
  if (summary.outputs.empty())
    throw Error("prepare: no dataset written: none of the " + std::to_string(entries.size()) +
                " listed files could be read" +
                (summary.failed.empty() ? ""
                                        : " (first: " + summary.failed[0].first + ": " +
                                              summary.failed[0].second + ")"));
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

std::string FormatSummary(const ProtocolSummary& s) {
  std::ostringstream o;
  char buf[200];
  std::snprintf(buf, sizeof buf, "%zu listed files, %zu missing, %zu datasets written, %.1f s\n",
                s.files, s.missing, s.outputs.size(), s.seconds);
  o << buf;
  for (const ProtocolSummary::Output& out : s.outputs) {
    o << out.path << ": " << out.summary.takes << " takes (";
    bool first = true;
    for (const auto& [subset, n] : out.takes_by_subset) {
      o << (first ? "" : ", ") << subset << " " << n;
      first = false;
    }
    std::snprintf(buf, sizeof buf, "), %zu frames, %.2f hours, %zu skipped\n", out.summary.frames,
                  out.summary.hours, out.summary.skipped.size());
    o << buf;
  }
  for (const std::string& path : s.not_written) o << path << ": not written, no readable take\n";
  for (const auto& [file, why] : s.failed) o << "  skipped " << file << ": " << why << "\n";
  return o.str();
}

}  // namespace ap
