// Dataset preparation; see prepare.h.
#include "offline/prepare.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/amass.h"
#include "core/bvh.h"
#include "core/error.h"
#include "offline/dataset.h"
#include "offline/retarget.h"

namespace ap {

namespace fs = std::filesystem;

std::vector<std::string> PrepareInputs(const PrepareOptions& o) {
  if (o.source != "bvh" && o.source != "amass")
    throw Error("prepare: --source must be 'bvh' or 'amass', not '" + o.source + "'");
  std::vector<std::string> files;
  if (!o.list.empty()) {
    std::ifstream in(o.list);
    if (!in) throw Error(o.list + ": cannot open split list");
    std::string line;
    while (std::getline(in, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (line.empty() || line[0] == '#') continue;
      files.push_back(o.root.empty() ? line : (fs::path(o.root) / line).string());
    }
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

Motion LoadAsSmpl(const std::string& path, const PrepareOptions& o) {
  Motion smpl;
  if (o.source == "amass") {
    smpl = LoadAmass(path).motion;
  } else {
    BvhReadOptions bo;
    bo.fps_override = FpsOverrideFor(path, o.fps_overrides);
    const Motion src = ReadBvhMotion(path, bo);
    const JointMap map =
        o.map == "auto" ? JointMap::Detect(src.skeleton) : JointMap::Resolve(o.map);
    smpl = Retarget(src, map).motion;
  }
  return Resample(smpl, o.fps);
}

PrepareSummary Prepare(const PrepareOptions& o) {
  if (o.out.empty()) throw Error("prepare: --out is required");
  if (o.num_trackers != 3 && o.num_trackers != 4) throw Error("prepare: --trackers must be 3 or 4");
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<std::string> files = PrepareInputs(o);
  std::vector<SequenceArrays> seqs(files.size());
  std::vector<std::string> errors(files.size());
  std::atomic<std::size_t> next{0}, done{0};
  auto worker = [&] {
    for (std::size_t i; (i = next++) < files.size();) {
      try {
        if (o.source == "amass" && !IsAmassMotionFile(files[i]))
          throw Error("not an AMASS motion file (no 'poses', or shape.npz)");
        const Motion m = LoadAsSmpl(files[i], o);
        if (m.num_frames < 2) throw Error("fewer than 2 frames");
        std::string name = files[i];
        if (!o.root.empty()) name = fs::relative(files[i], o.root).string();
        seqs[i] = MakeSequence(m, name, o.num_trackers);
      } catch (const std::exception& e) {
        errors[i] = e.what();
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
  s.hours = static_cast<double>(s.frames) / o.fps / 3600.0;
  if (kept.empty())
    throw Error("prepare: every input failed; first: " + s.skipped[0].first + ": " +
                s.skipped[0].second);
  DatasetInfo info;
  info.fps = o.fps;
  info.num_trackers = o.num_trackers;
  std::ostringstream d;
  d << "source=" << o.source << " root=" << o.root << " list=" << o.list << " map=" << o.map;
  info.description = d.str();
  fs::path out_dir = fs::path(o.out).parent_path();
  if (!out_dir.empty()) fs::create_directories(out_dir);
  WriteDataset(o.out, info, kept);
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

}  // namespace ap
