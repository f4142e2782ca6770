// Prepared datasets and the window sampler; see dataset.h and docs/dataset-format.md.
#include "offline/dataset.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/input_limits.h"
#include "core/json_limits.h"
#include "offline/metrics.h"
#include "runtime/features.h"

namespace ap {

namespace {

constexpr char kMagic[9] = "APDSET01";
// The JSON header (about 100 bytes a sequence: 0.3 MB for the 2,768 takes of P1-train) is
// parsed into a tree several times its size; the data itself is mapped, never copied.
constexpr std::uint64_t kMaxDatasetHeaderBytes = std::uint64_t(16) << 20;

// Per-frame widths of the arrays, in file order.
std::vector<std::pair<std::string, std::size_t>> ArrayWidths(int feature_dim) {
  return {{"features", static_cast<std::size_t>(feature_dim)},
          {"targets", kTargetDim},
          {"local_aa", 66},
          {"root", 3},
          {"positions", 66},
          {"head", 12}};
}

std::size_t FloatsPerFrame(int feature_dim) {
  std::size_t n = 0;
  for (const auto& a : ArrayWidths(feature_dim)) n += a.second;
  return n;
}

}  // namespace

SequenceArrays MakeSequence(const Motion& m, const std::string& name, int num_trackers) {
  if (m.skeleton.size() != 22) throw Error(name + ": MakeSequence needs an SMPL-22 motion");
  const std::size_t F = m.num_frames;
  std::vector<Mat3> G;
  std::vector<Vec3> P;
  m.GlobalPose(&G, &P);
  SequenceArrays s;
  s.name = name;
  s.frames = F;
  s.features.resize(F * FeatureDim(num_trackers));
  SequenceFeatures(G.data(), P.data(), F, 22, num_trackers, s.features.data());
  s.targets.resize(F * kTargetDim);
  s.local_aa.resize(F * 66);
  s.root.resize(F * 3);
  s.positions.resize(F * 66);
  s.head.resize(F * 12);
  for (std::size_t f = 0; f < F; ++f) {
    PoseTargets(&m.rotations[f * 22], &s.targets[f * kTargetDim]);
    for (int j = 0; j < 22; ++j) {
      const Vec3 aa = MatrixToAxisAngle(m.rotations[f * 22 + j]);
      for (int c = 0; c < 3; ++c) {
        s.local_aa[f * 66 + 3 * j + c] = static_cast<float>(aa[c]);
        s.positions[f * 66 + 3 * j + c] = static_cast<float>(P[f * 22 + j][c]);
      }
    }
    for (int c = 0; c < 3; ++c) s.root[f * 3 + c] = static_cast<float>(P[f * 22][c]);
    const Mat3& H = G[f * 22 + smpl::kHead];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s.head[f * 12 + 3 * r + c] = static_cast<float>(H(r, c));
    for (int c = 0; c < 3; ++c)
      s.head[f * 12 + 9 + c] = static_cast<float>(P[f * 22 + smpl::kHead][c]);
  }
  return s;
}

void WriteDataset(const std::string& path, const DatasetInfo& info,
                  const std::vector<SequenceArrays>& sequences) {
  const int D = 18 * info.num_trackers;
  nlohmann::json h;
  h["format"] = "avatarposer-dataset";
  h["version"] = 1;
  h["fps"] = info.fps;
  h["num_trackers"] = info.num_trackers;
  h["feature_dim"] = D;
  h["description"] = info.description;
  for (const auto& [name, width] : ArrayWidths(D)) h["arrays"].push_back({name, width});
  h["sequences"] = nlohmann::json::array();
  std::size_t offset = 0;
  for (const auto& s : sequences) {
    h["sequences"].push_back({{"name", s.name}, {"frames", s.frames}, {"offset", offset}});
    offset += s.frames * FloatsPerFrame(D);
  }
  h["total_floats"] = offset;
  std::string header = h.dump();
  header.resize((header.size() + 16 + 63) / 64 * 64 - 16, ' ');  // data starts 64-aligned
  const auto widths = ArrayWidths(D);
  auto arrays_of = [](const SequenceArrays& s) {
    return std::array<const std::vector<float>*, 6>{&s.features, &s.targets,   &s.local_aa,
                                                    &s.root,     &s.positions, &s.head};
  };
  for (const auto& s : sequences) {
    const auto arrays = arrays_of(s);
    for (std::size_t a = 0; a < arrays.size(); ++a)
      if (arrays[a]->size() != s.frames * widths[a].second)
        throw Error(path + ": sequence '" + s.name + "' has " + std::to_string(arrays[a]->size()) +
                    " values in '" + widths[a].first + "', expected " +
                    std::to_string(s.frames * widths[a].second));
  }
  AtomicFile f(path);  // a failed write leaves the old file unchanged
  const std::uint64_t len = header.size();
  f.Write(kMagic, 8);
  f.Write(&len, 8);
  f.Write(header);
  for (const auto& s : sequences)
    for (const std::vector<float>* a : arrays_of(s)) f.Write(a->data(), a->size() * sizeof(float));
  f.Commit();
}

std::shared_ptr<const Dataset> Dataset::Load(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(path + ": cannot open dataset (run `avatarposer prepare` first)");
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(path + ": not a regular file");
  }
  const auto size = static_cast<std::size_t>(st.st_size);
  if (size < 16) {
    ::close(fd);
    throw Error(path + ": not an avatarposer dataset (bad magic)");
  }
  // Read-only and shared: processes that load the same file (data-parallel ranks) share its
  // pages in the page cache instead of each holding a copy.
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (map == MAP_FAILED) throw Error(path + ": cannot map the dataset: " + std::strerror(errno));
  std::shared_ptr<const char> bytes(static_cast<const char*>(map), [size](const char* p) {
    ::munmap(const_cast<char*>(p), size);
  });
  return FromBytes(std::move(bytes), size, path);
}

std::shared_ptr<const Dataset> Dataset::Read(std::istream& in, const std::string& path) {
  const std::streamoff begin = in.tellg();
  in.seekg(0, std::ios::end);
  const std::streamoff end = in.tellg();
  in.seekg(begin);
  if (!in || begin < 0 || end < begin) throw Error(path + ": cannot read the dataset");
  const auto size = static_cast<std::size_t>(end - begin);
  std::shared_ptr<char[]> buffer(new char[std::max<std::size_t>(size, 1)]);
  if (!in.read(buffer.get(), static_cast<std::streamsize>(size)))
    throw Error(path + ": cannot read the dataset");
  return FromBytes(std::shared_ptr<const char>(buffer, buffer.get()), size, path);
}

std::shared_ptr<const Dataset> Dataset::FromBytes(std::shared_ptr<const char> bytes,
                                                  std::size_t size, const std::string& path) {
  std::uint64_t len = 0;
  if (size < 8 || std::memcmp(bytes.get(), kMagic, 8) != 0)
    throw Error(path + ": not an avatarposer dataset (bad magic)");
  // Every size the file states is checked against what the file holds before it is used.
  if (size < 16) throw Error(path + ": truncated or corrupt dataset header");
  std::memcpy(&len, bytes.get() + 8, 8);
  if (len > size - 16) throw Error(path + ": truncated or corrupt dataset header");
  CheckInputSize(path, "the dataset header claims", len, kMaxDatasetHeaderBytes);
  const std::string header(bytes.get() + 16, static_cast<std::size_t>(len));
  auto ds = std::make_shared<Dataset>();
  std::size_t total = 0;
  std::vector<std::tuple<std::string, std::size_t, std::size_t>> seqs;
  // A count of the header: a non-negative integer (a float of 7e42 converted to an integer is
  // undefined behaviour, found by fuzz_apds under UBSan).
  auto count = [&path](const nlohmann::json& v, const char* what) -> std::uint64_t {
    if (!v.is_number_integer() || (!v.is_number_unsigned() && v.get<std::int64_t>() < 0))
      throw Error(path + ": dataset header: '" + what + "' must be a non-negative integer");
    return v.get<std::uint64_t>();
  };
  try {
    const auto h = ParseJsonBounded(header.begin(), header.end(), path);
    if (h.is_discarded()) throw Error(path + ": bad dataset header: not JSON");
    if (count(h.at("version"), "version") != 1) throw Error(path + ": unsupported dataset version");
    ds->info_.fps = h.at("fps").get<double>();
    const auto trackers = count(h.at("num_trackers"), "num_trackers");
    ds->info_.num_trackers = trackers == 3 || trackers == 4 ? static_cast<int>(trackers) : 0;
    ds->info_.description = h.value("description", "");
    if (h.contains("feature_dim") && ds->info_.num_trackers != 0 &&
        h["feature_dim"] != 18 * ds->info_.num_trackers)
      throw Error(path + ": feature_dim " + h["feature_dim"].dump() + " does not match " +
                  std::to_string(ds->info_.num_trackers) + " trackers (18 per tracker)");
    total = count(h.at("total_floats"), "total_floats");
    for (const auto& s : h.at("sequences"))
      seqs.emplace_back(s.at("name").get<std::string>(), count(s.at("frames"), "frames"),
                        count(s.at("offset"), "offset"));
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": bad dataset header: " + e.what());
  }
  if (ds->info_.num_trackers != 3 && ds->info_.num_trackers != 4)
    throw Error(path + ": num_trackers must be 3 or 4");
  if (!(ds->info_.fps >= 1 && ds->info_.fps <= 1000))
    throw Error(path + ": fps must be in [1, 1000]");
  const std::size_t data_start = 16 + static_cast<std::size_t>(len);
  const std::uint64_t file_floats = (size - data_start) / sizeof(float);
  if (total > file_floats || (total == 0 && !seqs.empty()))
    throw Error(path + ": truncated: the header promises " + std::to_string(total) +
                " floats of data, the file holds " + std::to_string(file_floats));
  // The floats in place (WriteDataset aligns them to 64 bytes), else an aligned copy.
  const char* data = bytes.get() + data_start;
  if (reinterpret_cast<std::uintptr_t>(data) % alignof(float) == 0) {
    ds->data_ = reinterpret_cast<const float*>(data);
    ds->storage_ = std::move(bytes);
  } else {
    auto copy = std::make_shared<std::vector<float>>(total);
    std::memcpy(copy->data(), data, total * sizeof(float));
    ds->data_ = copy->data();
    ds->storage_ = std::shared_ptr<const void>(copy, copy->data());
  }
  const float* const data_end = ds->data_ + total;
  const float* bad = std::find_if(ds->data_, data_end, [](float v) { return !std::isfinite(v); });
  if (bad != data_end)
    throw Error(path + ": value " + std::to_string(bad - ds->data_) + " of the data is not finite");
  const int D = ds->feature_dim();
  const std::size_t per_frame = FloatsPerFrame(D);
  std::size_t end_of_previous = 0;
  for (const auto& [name, frames, offset] : seqs) {
    // Overflow-safe: offset + frames * per_frame <= total.
    if (offset > total || frames > (total - offset) / per_frame)
      throw Error(path + ": sequence '" + name + "' lies outside the data");
    if (frames == 0) throw Error(path + ": sequence '" + name + "' has no frames");
    if (offset < end_of_previous)
      throw Error(path + ": sequence '" + name + "' overlaps the one before it");
    end_of_previous = offset + frames * per_frame;
    SequenceView v;
    v.name = name;
    v.frames = frames;
    const float* p = ds->data_ + offset;
    const float** fields[] = {&v.features, &v.targets, &v.local_aa, &v.root, &v.positions, &v.head};
    const auto widths = ArrayWidths(D);
    for (std::size_t a = 0; a < widths.size(); ++a) {
      *fields[a] = p;
      p += frames * widths[a].second;
    }
    ds->views_.push_back(std::move(v));
  }
  return ds;
}

std::size_t Dataset::total_frames() const {
  std::size_t n = 0;
  for (const auto& v : views_) n += v.frames;
  return n;
}

void SplitSequences(const std::vector<std::string>& names, double val_fraction, std::uint64_t seed,
                    std::vector<std::size_t>* train, std::vector<std::size_t>* val) {
  const std::size_t n = names.size();
  // FNV-1a over the seed's bytes and the name, then a final mix (splitmix64).
  auto hash = [seed](const std::string& name) {
    std::uint64_t h = 1469598103934665603ull;
    auto add = [&h](unsigned char c) { h = (h ^ c) * 1099511628211ull; };
    for (int b = 0; b < 8; ++b) add(static_cast<unsigned char>(seed >> (8 * b)));
    for (char c : name) add(static_cast<unsigned char>(c));
    h ^= h >> 30;
    h *= 0xbf58476d1ce4e5b9ull;
    h ^= h >> 27;
    h *= 0x94d049bb133111ebull;
    return h ^ (h >> 31);
  };
  std::vector<std::pair<std::uint64_t, std::size_t>> keyed(n);
  for (std::size_t i = 0; i < n; ++i) keyed[i] = {hash(names[i]), i};
  std::sort(keyed.begin(), keyed.end());  // equal hashes (equal names): by index
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = keyed[i].second;
  const std::size_t n_val =
      static_cast<std::size_t>(std::clamp(val_fraction, 0.0, 1.0) * static_cast<double>(n) + 0.5);
  val->assign(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n_val));
  train->assign(order.begin() + static_cast<std::ptrdiff_t>(n_val), order.end());
  std::sort(train->begin(), train->end());
  std::sort(val->begin(), val->end());
}

WindowSampler::WindowSampler(std::shared_ptr<const Dataset> data,
                             std::vector<std::size_t> sequences, SamplerOptions options)
    : data_(std::move(data)), sequences_(std::move(sequences)), options_(options) {}

namespace {

// The ground truth's foot contacts (left, right) of the window frames at sequence times
// t0 + k * speed, k < T, from its joint positions; the apparent speed of a foot is its speed in
// the sequence times the playback speed.
void WindowContacts(const SequenceView& s, double fps, double t0, double speed, std::size_t T,
                    float* out) {
  const auto position = [&](std::size_t f, int j) {
    const float* p = s.positions + (f * smpl::kNumJoints + static_cast<std::size_t>(j)) * 3;
    return Vec3(p[0], p[1], p[2]);
  };
  for (std::size_t k = 0; k < T; ++k) {
    const double t = t0 + static_cast<double>(k) * speed;
    std::size_t a = std::min(static_cast<std::size_t>(std::max(t, 0.0)), s.frames - 1);
    if (a + 1 >= s.frames) a = s.frames >= 2 ? s.frames - 2 : 0;  // the last frame: the step before
    const std::size_t b = std::min(a + 1, s.frames - 1);
    for (int side = 0; side < 2; ++side) {
      const int j = side == 0 ? smpl::kLeftFoot : smpl::kRightFoot;
      out[2 * k + static_cast<std::size_t>(side)] =
          FootStands(position(a, j), position(b, j), fps * speed) ? 1.f : 0.f;
    }
  }
}

}  // namespace

void WindowSampler::Sample(std::uint64_t first, int batch, int window, float* features,
                           float* targets, float* contacts) {
  if (window < 1) throw Error("WindowSampler: window must be at least 1 frame");
  const std::size_t T = static_cast<std::size_t>(window);
  // Cumulative window counts of the usable sequences.
  std::vector<std::size_t> seqs;
  std::vector<double> weights;
  for (std::size_t i : sequences_) {
    const std::size_t F = (*data_)[i].frames;
    if (F >= T) {
      seqs.push_back(i);
      weights.push_back(static_cast<double>(F - T + 1));
    }
  }
  if (seqs.empty())
    throw Error("WindowSampler: no sequence has " + std::to_string(window) + " frames");
  std::discrete_distribution<std::size_t> pick(weights.begin(), weights.end());
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int D = data_->feature_dim();
  const int n = data_->info().num_trackers;
  for (int b = 0; b < batch; ++b) {
    std::mt19937_64 rng(WindowSeed(options_.seed, first + static_cast<std::uint64_t>(b)));
    pick.reset();  // no state carried from the window before
    const SequenceView& s = (*data_)[seqs[pick(rng)]];
    const std::size_t start = std::uniform_int_distribution<std::size_t>(0, s.frames - T)(rng);
    float* x = features + static_cast<std::size_t>(b) * T * D;
    float* y = targets + static_cast<std::size_t>(b) * T * kTargetDim;
    std::copy_n(s.features + start * D, T * D, x);
    std::copy_n(s.targets + start * kTargetDim, T * kTargetDim, y);
    double t0 = static_cast<double>(start), speed = 1;
    if (options_.augment) speed = Remake(s, start, T, rng, x, y, &t0);
    float* c = contacts ? contacts + static_cast<std::size_t>(b) * T * 2 : nullptr;
    if (c) WindowContacts(s, data_->info().fps, t0, speed, T, c);
    if (options_.augment) {
      const Mat3 yaw = AxisRotation(1, 2 * kPi * unit(rng));
      const double m = options_.max_shift_m;
      const Vec3 shift(m * (2 * unit(rng) - 1), 0, m * (2 * unit(rng) - 1));
      TransformFeatures(x, T, n, yaw, shift);
      TransformTargets(y, T, yaw);
      if (options_.mirror && unit(rng) < 0.5) {
        MirrorFeatures(x, T, n);
        MirrorTargets(y, T);
        if (c)
          for (std::size_t k = 0; k < T; ++k) std::swap(c[2 * k], c[2 * k + 1]);
      }
      if (options_.max_twist_deg > 0 || options_.max_twist_rate_dps > 0) {
        const std::vector<int>& joints = TrackerJoints(n);
        std::vector<double> angles(static_cast<std::size_t>(n), 0.0), rates = angles;
        const double per_frame = kPi / 180 / data_->info().fps;
        for (int i = 0; i < n; ++i) {
          if (!IsLeafTracker(joints[static_cast<std::size_t>(i)])) continue;
          angles[static_cast<std::size_t>(i)] =
              options_.max_twist_deg * kPi / 180 * (2 * unit(rng) - 1);
          if (options_.max_twist_rate_dps > 0)
            rates[static_cast<std::size_t>(i)] =
                options_.max_twist_rate_dps * per_frame * (2 * unit(rng) - 1);
        }
        TwistLeafTrackers(x, y, T, n, angles.data(), rates.data());
      }
    }
  }
}

double WindowSampler::Remake(const SequenceView& s, std::size_t start, std::size_t T,
                             std::mt19937_64& rng, float* x, float* y, double* t0_out) {
  const SamplerOptions& o = options_;
  const bool speed = o.min_speed != 1 || o.max_speed != 1;
  const bool body = o.max_stature_m > 0 || o.max_limb_ratio > 0;
  *t0_out = static_cast<double>(start);
  double playback = 1;
  if (!speed && !body && !o.device.any()) return playback;
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto between = [&](double lo, double hi) { return lo + (hi - lo) * unit(rng); };
  const int n = data_->info().num_trackers;
  std::vector<TrackerPose> poses((T + 1) * static_cast<std::size_t>(n));
  if (speed || body) {
    // The fastest speed whose window (and the frame before it) fits in the sequence.
    const double fits = static_cast<double>(s.frames - 1) / static_cast<double>(T);
    const double v = std::min(speed ? between(o.min_speed, o.max_speed) : 1.0, fits);
    const double t0 = v + (static_cast<double>(s.frames - 1) - static_cast<double>(T) * v) *
                              (speed ? unit(rng) : 0.0);
    BodyProportions p;
    if (o.max_stature_m > 0) p.stature = StatureFactor(between(o.min_stature_m, o.max_stature_m));
    if (o.max_limb_ratio > 0) {
      p.arms = between(1 - o.max_limb_ratio, 1 + o.max_limb_ratio);
      p.legs = between(1 - o.max_limb_ratio, 1 + o.max_limb_ratio);
    }
    // Without a speed the window keeps its start (frame `start` is time `start`), one frame
    // later where the window begins the sequence (frame 0 has no frame before it).
    const double t = speed || v < 1 ? t0 : std::max(static_cast<double>(start), 1.0);
    SynthesizeWindow(s, t, v, p, n, T, poses.data(), y);
    *t0_out = t;
    playback = v;
  } else {
    PosesFromFeatures(s, n, start, T, poses.data());
  }
  if (o.device.any()) PerturbTrackers(o.device, T, n, rng, poses.data());
  FeaturesFromPoses(poses.data(), T, n, x);
  return playback;
}

DatasetPart LoadDatasetPart(const std::string& spec, double val_fraction,
                            std::uint64_t split_seed) {
  std::string path = spec, part;
  const auto hash = spec.rfind('#');
  if (hash != std::string::npos) {
    path = spec.substr(0, hash);
    part = spec.substr(hash + 1);
    if (part != "train" && part != "val")
      throw Error("dataset '" + spec + "': the part after # must be 'train' or 'val'");
  }
  DatasetPart r;
  r.data = Dataset::Load(path);
  std::vector<std::size_t> train, val;
  if (part.empty()) {
    train.resize(r.data->size());
    std::iota(train.begin(), train.end(), 0);
  } else {
    std::vector<std::string> names;
    for (std::size_t i = 0; i < r.data->size(); ++i) names.push_back((*r.data)[i].name);
    SplitSequences(names, val_fraction, split_seed, &train, &val);
  }
  r.sequences = part == "val" ? val : train;
  return r;
}

std::unique_ptr<WindowSource> MakeWindowSource(const std::string& spec, double val_fraction,
                                               std::uint64_t split_seed,
                                               const SamplerOptions& options) {
  DatasetPart part = LoadDatasetPart(spec, val_fraction, split_seed);
  return std::make_unique<WindowSampler>(part.data, std::move(part.sequences), options);
}

}  // namespace ap
