// Every BVH file of the data (AP_DATA_DIR) and assimp's CMU samples: read, write back (%.6g
// text), read again; the FK positions must agree. Under ASan/UBSan every 25th file only.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <thread>

#include "../file_fixtures.h"
#include "core/error.h"
#include "io/bvh.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define AP_BVH_DATA_SANITIZED 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) && !defined(AP_BVH_DATA_SANITIZED)
#define AP_BVH_DATA_SANITIZED 1
#endif

namespace ap {
namespace {

namespace fs = std::filesystem;

#ifdef AP_BVH_DATA_SANITIZED
constexpr std::size_t kStride = 25;
constexpr int kThreads = 1;
#else
constexpr std::size_t kStride = 1;
constexpr int kThreads = 2;
#endif

// %.6g keeps 6 significant digits of every angle and position; near gimbal lock the re-derived
// Euler angles differ from the file's, so allow 2e-5 of the motion's size
// (the worst file, a CMU salsa take, differs by 6e-6).
constexpr double kRelativeTolerance = 2e-5;

std::vector<std::string> DataFiles() {
  std::vector<std::string> files;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(AP_DATA_DIR, ec), end; !ec && it != end;
       it.increment(ec)) {
    std::string ext = it->path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (it->is_regular_file() && ext == ".bvh") files.push_back(it->path().string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

struct Result {
  std::size_t frames = 0;
  double rel_err = 0;
  std::string error;  // empty: ok
};

// Largest FK position difference relative to the largest distance from the origin.
double FkError(const Motion& a, const Motion& b) {
  std::vector<Vec3> pa, pb;
  a.GlobalPose(nullptr, &pa);
  b.GlobalPose(nullptr, &pb);
  double err = 0, size = 1e-9;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    err = std::max(err, (pa[i] - pb[i]).norm());
    size = std::max(size, pa[i].norm());
  }
  return err / size;
}

Result RoundTrip(const std::string& path, const std::string& tmp) {
  Result r;
  try {
    const BvhFile a = ReadBvh(path);
    WriteBvh(tmp, a);
    const BvhFile b = ReadBvh(tmp);
    r.frames = a.motion.num_frames;
    if (b.motion.num_frames != a.motion.num_frames || b.joints.size() != a.joints.size() ||
        b.motion.skeleton.names != a.motion.skeleton.names ||
        b.motion.skeleton.parents != a.motion.skeleton.parents ||
        b.num_channels() != a.num_channels()) {
      r.error = "layout changed in the round trip";
      return r;
    }
    if (std::abs(b.motion.fps - a.motion.fps) > 1e-6 * a.motion.fps) {
      r.error =
          "fps changed: " + std::to_string(a.motion.fps) + " -> " + std::to_string(b.motion.fps);
      return r;
    }
    r.rel_err = FkError(a.motion, b.motion);
    if (!(r.rel_err <= kRelativeTolerance))
      r.error = "FK positions differ by " + std::to_string(r.rel_err) + " relative";
  } catch (const Error& e) {
    r.error = e.what();
  }
  return r;
}

TEST(BvhData, EveryFileRoundTrips) {
  std::vector<std::string> all = DataFiles();
  const std::size_t in_data = all.size();
  for (const char* f :
       {"/usr/share/assimp/models/BVH/01_01.bvh", "/usr/share/assimp/models/BVH/01_03.bvh"}) {
    if (fs::exists(f)) {
      all.push_back(f);
    } else {
      std::printf("[ BvhData ] note: %s not found (assimp models not installed)\n", f);
    }
  }
  std::vector<std::string> files;
  for (std::size_t i = 0; i < all.size(); i += kStride) files.push_back(all[i]);
  ASSERT_FALSE(files.empty()) << "no .bvh files under " << AP_DATA_DIR;

  // The writer fsyncs every file; on tmpfs (/dev/shm) that costs nothing.
  const fs::path base = fs::is_directory("/dev/shm") && ::access("/dev/shm", W_OK) == 0
                            ? fs::path("/dev/shm")
                            : fs::temp_directory_path();
  const test::TempDir scratch("ap_bvh_data", base);
  const fs::path dir = scratch.path();
  std::vector<Result> results(files.size());
  std::atomic<std::size_t> next{0};
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const std::string tmp = (dir / ("rt" + std::to_string(t) + ".bvh")).string();
      for (std::size_t i; (i = next++) < files.size();) results[i] = RoundTrip(files[i], tmp);
    });
  }
  for (std::thread& th : threads) th.join();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::size_t frames = 0, failed = 0;
  double worst = 0;
  std::string worst_file;
  for (std::size_t i = 0; i < files.size(); ++i) {
    frames += results[i].frames;
    if (!results[i].error.empty()) {
      ++failed;
      ADD_FAILURE() << files[i] << ": " << results[i].error;
    }
    if (results[i].rel_err > worst) {
      worst = results[i].rel_err;
      worst_file = files[i];
    }
  }
#ifdef AP_BVH_DATA_SANITIZED
  std::printf("[ BvhData ] sanitizer build: every %zuth file only\n", kStride);
#endif
  std::printf(
      "[ BvhData ] read, wrote and re-read %zu of %zu BVH files (%zu under %s), %zu frames, "
      "%zu failed, %.2f s on %d thread(s); worst FK difference %.3g relative (%s)\n",
      files.size(), all.size(), in_data, AP_DATA_DIR, frames, failed, seconds, kThreads, worst,
      worst_file.c_str());
  EXPECT_GT(frames, 0u);
}

}  // namespace
}  // namespace ap
