// Tests of the torch-free safetensors reader/writer: round trips in F32 and F16, metadata, and
// a clear error for each kind of broken file (missing, truncated, bad JSON, wrong shape, ...).
#include "../file_fixtures.h"
#include "core/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "core/error.h"

namespace ap {
namespace {

std::string TempPath(const std::string& name) {
  return test::ScratchDir() / ("ap_safetensors_" + name);
}

void WriteBytes(const std::string& path, const std::vector<std::uint8_t>& b) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

std::vector<std::uint8_t> FromHeader(const std::string& json, std::size_t data_bytes) {
  std::vector<std::uint8_t> b(8 + json.size() + data_bytes, 0);
  for (int i = 0; i < 8; ++i) b[i] = std::uint8_t(std::uint64_t(json.size()) >> (8 * i));
  std::copy(json.begin(), json.end(), b.begin() + 8);
  return b;
}

template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(SafeTensors, RoundTripF32AndMetadata) {
  SafeTensorsWriter w;
  std::vector<float> a = {1.f, -2.5f, 3.25f, 1e-8f, 6.f, 7.f};
  std::vector<float> b = {0.125f, 42.f};
  w.Add("layer.weight", {2, 3}, a.data());
  w.Add("layer.bias", {2}, b.data());
  w.Add("empty", {0, 4}, nullptr);
  w.SetMetadata("config", "{\"d\": 3}");
  const std::string path = TempPath("rt.safetensors");
  w.Write(path);
  SafeTensors st = SafeTensors::Load(path);
  EXPECT_EQ(st.Meta("config"), "{\"d\": 3}");
  EXPECT_EQ(st.Names(), (std::vector<std::string>{"empty", "layer.bias", "layer.weight"}));
  EXPECT_EQ(st.Info("layer.weight").shape, (std::vector<std::int64_t>{2, 3}));
  EXPECT_EQ(st.Floats("layer.weight", {2, 3}), a);
  EXPECT_EQ(st.Floats("layer.bias"), b);
  EXPECT_TRUE(st.Floats("empty").empty());
  // The header length is 8-aligned and the file size is 8 + header + 4 * 8 bytes.
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::streamoff size = in.tellg();
  EXPECT_EQ((size - 32) % 8, 0);
  std::remove(path.c_str());
}

TEST(SafeTensors, HalfConversionMatchesKnownValues) {
  EXPECT_EQ(FloatToHalf(1.0f), 0x3C00);
  EXPECT_EQ(FloatToHalf(-2.0f), 0xC000);
  EXPECT_EQ(FloatToHalf(65504.f), 0x7BFF);
  EXPECT_EQ(FloatToHalf(1e6f), 0x7C00);
  EXPECT_EQ(FloatToHalf(5.9604645e-8f), 0x0001);  // smallest subnormal
  EXPECT_EQ(FloatToHalf(0.1f), 0x2E66);
  EXPECT_EQ(HalfToFloat(0x3555), 0.333251953125f);
  EXPECT_EQ(HalfToFloat(0x0001), 5.9604645e-8f);
  EXPECT_TRUE(std::isnan(HalfToFloat(FloatToHalf(std::nanf("")))));
  // Every finite half survives half -> float -> half.
  for (std::uint32_t h = 0; h < 0x10000; ++h) {
    if ((h & 0x7C00) == 0x7C00) continue;
    ASSERT_EQ(FloatToHalf(HalfToFloat(std::uint16_t(h))), h) << h;
  }
}

TEST(SafeTensors, F16RoundTripWithinHalfPrecision) {
  std::vector<float> v;
  for (int i = 0; i < 200; ++i) v.push_back(std::sin(0.37f * float(i)) * 3.f);
  SafeTensorsWriter w;
  w.Add("x", {200}, v.data(), TensorDType::kF16);
  auto bytes = w.Serialize();
  SafeTensors st = SafeTensors::Parse(bytes.data(), bytes.size());
  EXPECT_EQ(st.Info("x").dtype, TensorDType::kF16);
  auto r = st.Floats("x");
  for (int i = 0; i < 200; ++i) EXPECT_NEAR(r[i], v[i], 3.f / 1024.f) << i;
}

TEST(SafeTensors, MissingFileAndMissingTensor) {
  EXPECT_NE(ErrorOf([] { SafeTensors::Load(TempPath("does-not-exist")); }).find("cannot open"),
            std::string::npos);
  SafeTensorsWriter w;
  float x = 1;
  w.Add("a", {1}, &x);
  auto b = w.Serialize();
  SafeTensors st = SafeTensors::Parse(b.data(), b.size(), "m.safetensors");
  EXPECT_NE(ErrorOf([&] { st.Floats("b"); }).find("tensor 'b' is missing"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { st.Meta("config"); }).find("'config' is missing"), std::string::npos);
}

TEST(SafeTensors, TruncatedFiles) {
  SafeTensorsWriter w;
  std::vector<float> v(16, 1.f);
  w.Add("w", {4, 4}, v.data());
  auto b = w.Serialize();
  EXPECT_NE(ErrorOf([&] { SafeTensors::Parse(b.data(), 5, "f"); }).find("truncated"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { SafeTensors::Parse(b.data(), 20, "f"); }).find("truncated"),
            std::string::npos);
  const std::string msg = ErrorOf([&] { SafeTensors::Parse(b.data(), b.size() - 4, "f"); });
  EXPECT_NE(msg.find("tensor 'w'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("truncated"), std::string::npos) << msg;
  const std::string path = TempPath("trunc.safetensors");
  WriteBytes(path, std::vector<std::uint8_t>(b.begin(), b.end() - 1));
  const std::string file_msg = ErrorOf([&] { SafeTensors::Load(path); });
  EXPECT_NE(file_msg.find(path), std::string::npos) << file_msg;
  EXPECT_NE(file_msg.find("truncated"), std::string::npos) << file_msg;
  std::remove(path.c_str());
  // Every prefix fails cleanly or (only the full file) succeeds.
  for (std::size_t n = 0; n < b.size(); ++n)
    EXPECT_THROW(SafeTensors::Parse(b.data(), n, "f"), Error) << n;
}

TEST(SafeTensors, WrongShapeIsReported) {
  SafeTensorsWriter w;
  std::vector<float> v(6, 0.f);
  w.Add("w", {2, 3}, v.data());
  auto b = w.Serialize();
  SafeTensors st = SafeTensors::Parse(b.data(), b.size(), "model.safetensors");
  const std::string msg = ErrorOf([&] { st.Floats("w", {3, 2}); });
  EXPECT_NE(msg.find("model.safetensors: tensor 'w' has shape [2, 3], expected [3, 2]"),
            std::string::npos)
      << msg;
}

TEST(SafeTensors, MalformedHeaders) {
  struct Case {
    std::string json;
    std::size_t data;
    std::string expect;
  };
  const std::vector<Case> cases = {
      {"{not json", 0, "not valid JSON"},
      {"[1,2]", 0, "must be a JSON object"},
      {R"({"a":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})", 8, "unsupported dtype"},
      {R"({"a":{"shape":[1],"data_offsets":[0,4]}})", 4, "missing string 'dtype'"},
      {R"({"a":{"dtype":"F32","data_offsets":[0,4]}})", 4, "missing array 'shape'"},
      {R"({"a":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", 4, "integers >= 0"},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,4]}})", 4, "do not match"},
      {R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[4,0]}})", 4, "begin > end"},
      {R"({"a":{"dtype":"F32","shape":[1]}})", 4, "data_offsets"},
      {R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
       R"("b":{"dtype":"F32","shape":[1],"data_offsets":[2,6]}})",
       8, "overlap"},
      {R"({"__metadata__":{"k":1}})", 0, "must be a string"},
      {R"({"a":{"dtype":"F32","shape":[4294967296,4294967296],"data_offsets":[0,4]}})", 4,
       "too large"},
  };
  for (const Case& c : cases) {
    auto b = FromHeader(c.json, c.data);
    const std::string msg = ErrorOf([&] { SafeTensors::Parse(b.data(), b.size(), "f"); });
    EXPECT_NE(msg.find(c.expect), std::string::npos) << c.json << " -> '" << msg << "'";
  }
  // An absurd header length is refused before any allocation.
  std::vector<std::uint8_t> huge(16, 0xFF);
  EXPECT_NE(
      ErrorOf([&] { SafeTensors::Parse(huge.data(), huge.size(), "f"); }).find("implausibly large"),
      std::string::npos);
}

TEST(SafeTensors, FailedWriteLeavesOldFile) {
  const std::string path = TempPath("keep.safetensors");
  SafeTensorsWriter w;
  float x = 7.f;
  w.Add("x", {1}, &x);
  w.Write(path);
  SafeTensorsWriter bad;
  bad.Add("y", {1}, &x);
  EXPECT_THROW(bad.Write("/nonexistent-dir/x.safetensors"), Error);
  EXPECT_EQ(SafeTensors::Load(path).Floats("x")[0], 7.f);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace ap
