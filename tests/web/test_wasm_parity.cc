// The WebAssembly runtime (build-web/avatarposer.mjs, `make web-runtime`) against the native one
// on a real take (CMU 01_01, Debian's assimp-testmodels): the same float trackers go through the
// native C API in this process and through the module's createEngine/push/pose in node
// (wasm_take.mjs); every push produces the same number of model frames and the joint positions
// agree within 1e-4 m, for the shipped model with `run --floor off`'s options, at f32 and int8,
// and with the input and output in OpenXR's convention.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../file_fixtures.h"
#include "../run_command.h"
#include "avatarposer/avatarposer.h"
#include "offline/take_trackers.h"
#include "runtime/kernels.h"

namespace ap {
namespace {

const std::string kWebDir = AP_SOURCE_DIR "/build-web";
const std::string kModel = AP_SOURCE_DIR "/models/avatarposer.safetensors";
const std::string kTake = "/usr/share/assimp/models/BVH/01_01.bvh";

struct Frame {
  double time;
  std::vector<ap_tracker> trackers;
};

std::vector<Frame> TakeFrames(int num_trackers) {
  const TakeTrackers take = TrackersFromBvh(kTake, "auto", 0.0, num_trackers);
  std::vector<Frame> frames;
  for (const TrackerFrame& f : take.tracking.frames) {
    Frame out{f.time, {}};
    for (int i = 0; i < num_trackers; ++i) {
      const TrackerSample& s = f.trackers[i];
      ap_tracker t{};
      for (int c = 0; c < 3; ++c) t.position[c] = static_cast<float>(s.position[c]);
      const double q[4] = {s.rotation.w(), s.rotation.x(), s.rotation.y(), s.rotation.z()};
      for (int c = 0; c < 4; ++c) t.rotation[c] = static_cast<float>(q[c]);
      t.valid = s.valid ? 1 : 0;
      out.trackers.push_back(t);
    }
    frames.push_back(out);
  }
  return frames;
}

template <typename T>
void Put(std::string* out, T v) {
  out->append(reinterpret_cast<const char*>(&v), sizeof v);
}

// wasm_take.mjs's input file.
void WriteFrames(const std::string& path, const std::vector<Frame>& frames, int num_trackers) {
  std::string bytes;
  Put<std::int32_t>(&bytes, static_cast<std::int32_t>(frames.size()));
  Put<std::int32_t>(&bytes, num_trackers);
  for (const Frame& f : frames) {
    Put(&bytes, f.time);
    for (const ap_tracker& t : f.trackers) {
      for (float x : t.position) Put(&bytes, x);
      for (float x : t.rotation) Put(&bytes, x);
      Put<std::int32_t>(&bytes, t.valid);
    }
  }
  std::ofstream(path, std::ios::binary) << bytes;
}

struct Step {
  int produced = 0;
  std::vector<float> positions;  // 66, NaN before the first pose
};

std::vector<Step> ReadSteps(const std::string& path, std::size_t frames) {
  const std::string bytes = test::Slurp(path);
  const std::size_t each = 4 + 66 * 4;
  std::vector<Step> steps;
  if (bytes.size() != frames * each) return steps;
  for (std::size_t f = 0; f < frames; ++f) {
    Step s;
    std::int32_t produced = 0;
    std::memcpy(&produced, bytes.data() + f * each, 4);
    s.produced = produced;
    s.positions.resize(66);
    std::memcpy(s.positions.data(), bytes.data() + f * each + 4, 66 * 4);
    steps.push_back(s);
  }
  return steps;
}

// The native C API's steps; `coords`: the trackers are in that convention and the positions
// read in it, as the module's options.coords does.
std::vector<Step> NativeSteps(const std::vector<Frame>& frames, const ap_options& o,
                              ap_coords coords) {
  char err[512];
  ap_engine* e = ap_engine_create(kModel.c_str(), &o, err, sizeof err);
  EXPECT_NE(e, nullptr) << err;
  std::vector<Step> steps;
  if (!e) return steps;
  for (const Frame& f : frames) {
    std::vector<ap_tracker> t = f.trackers;
    EXPECT_EQ(ap_convert_trackers(coords, t.data(), static_cast<int>(t.size())), 0);
    Step s;
    s.produced = ap_engine_push(e, f.time, t.data(), static_cast<int>(t.size()));
    EXPECT_GE(s.produced, 0) << ap_engine_last_error(e);
    s.positions.assign(66, std::nanf(""));
    ap_pose pose;
    if (ap_engine_get_pose(e, &pose) == 0) {
      EXPECT_EQ(ap_convert_pose(coords, &pose), 0);
      std::memcpy(s.positions.data(), pose.position, sizeof pose.position);
    }
    steps.push_back(s);
  }
  ap_engine_destroy(e);
  return steps;
}

struct Parity {
  std::string label, options_json;  // the module's options
  ap_precision precision;
  ap_coords coords;
  double tolerance_m;
};

void ExpectParity(const Parity& p) {
  ASSERT_TRUE(std::filesystem::exists(kWebDir + "/avatarposer.mjs") &&
              std::filesystem::exists(kWebDir + "/avatarposer.wasm"))
      << kWebDir << "/avatarposer.mjs or .wasm is missing: run make web-runtime";
  const std::vector<Frame> frames = TakeFrames(3);
  ASSERT_GT(frames.size(), 100u);
  const test::TempDir dir("ap_wasm_parity");
  const std::string in = dir / "trackers.bin", out = dir / "poses.bin";
  // In the module, the trackers come in the options' convention: convert them here first.
  std::vector<Frame> given = frames;
  for (Frame& f : given) ap_convert_trackers(p.coords, f.trackers.data(), 3);
  WriteFrames(in, given, 3);
  const test::CommandResult r = test::RunCommand(
      "node --no-experimental-fetch '" AP_SOURCE_DIR "/tests/web/wasm_take.mjs' '" + kWebDir +
      "' '" + kModel + "' '" + in + "' '" + out + "' '" + p.options_json + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output << r.error;
  const std::vector<Step> wasm = ReadSteps(out, frames.size());
  ASSERT_EQ(wasm.size(), frames.size()) << "wasm_take.mjs wrote a short file";

  ap_options o;
  ap_options_default(&o);
  o.floor = 0;
  o.precision = p.precision;
  const std::vector<Step> native = NativeSteps(given, o, p.coords);
  ASSERT_EQ(native.size(), frames.size());
  double worst = 0;
  int model_frames = 0;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    ASSERT_EQ(wasm[f].produced, native[f].produced) << p.label << ": push " << f;
    model_frames += native[f].produced;
    for (int i = 0; i < 66; ++i) {
      const float a = wasm[f].positions[i], b = native[f].positions[i];
      ASSERT_EQ(std::isnan(a), std::isnan(b)) << p.label << ": push " << f;
      if (!std::isnan(a)) worst = std::max(worst, static_cast<double>(std::abs(a - b)));
    }
  }
  EXPECT_GT(model_frames, 1000);
  EXPECT_LT(worst, p.tolerance_m) << p.label;
  std::printf("%s: %d model frames, largest joint position difference %.3g m\n", p.label.c_str(),
              model_frames, worst);
}

TEST(WasmParity, ShippedModelF32) {
  ExpectParity(
      {"f32", R"({"floor":"off","precision":"f32"})", AP_PRECISION_F32, AP_COORDS_SMPL, 1e-4});
}

// The int8 products are the native ones bit for bit (the same integer sums and epilogue), but
// each row of activations is rounded to int8 from float32 values that differ in their last bits
// (products without FMA in WebAssembly, with it in AVX-512): a value that lands on the other
// side of a rounding step moves the body by up to millimetres, hence 5 mm.
TEST(WasmParity, ShippedModelInt8) {
  // The module's int8 layers run their first feed-forward product in bf16, as the native ones
  // do where the CPU has AVX512-BF16 (network.cc, Ff1Precision); elsewhere the native one is f32.
  if (!kernels::HasFastPrecision(kernels::Precision::kBF16))
    GTEST_SKIP()
        << "this CPU has no AVX512-BF16: its int8 network is another one than the module's";
  ExpectParity(
      {"int8", R"({"floor":"off","precision":"int8"})", AP_PRECISION_INT8, AP_COORDS_SMPL, 5e-3});
}

TEST(WasmParity, OpenXrCoordinates) {
  ExpectParity({"openxr", R"({"floor":"off","coords":"openxr"})", AP_PRECISION_AUTO,
                AP_COORDS_OPENXR, 1e-4});
}

}  // namespace
}  // namespace ap
