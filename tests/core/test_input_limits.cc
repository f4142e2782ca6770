// The readers' memory bounds (core/input_limits.h, docs/formats.md "Input limits"): small files
// that claim huge payloads (.npz members, .npy, .glb / .gltf, .safetensors) are refused from
// their stated sizes with the file, the member, the size and the limit in the message, before
// anything large is allocated or inflated; honest files of the same make still load.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

#include "../container_fixtures.h"
#include "../file_fixtures.h"
#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/input_limits.h"
#include "core/safetensors.h"
#include "io/amass.h"
#include "io/gltf.h"
#include "io/npy.h"

namespace ap {
namespace {

std::string Write(const std::string& name, const std::string& bytes) {
  const std::string path = test::ScratchDir() / name;
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

// A file of `bytes` made `size` bytes long with a hole (no disk, no memory).
std::string WriteSparse(const std::string& name, const std::string& bytes, std::uint64_t size) {
  const std::string path = Write(name, bytes);
  std::filesystem::resize_file(path, size);
  return path;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

#define EXPECT_HAS(text, part) EXPECT_NE((text).find(part), std::string::npos) << (text)

constexpr std::uint64_t kIssueFrames = 2000000;  // issue 33's file: (2000000, 156) float64

TEST(InputLimits, NpzMemberOverTheLimitIsRefusedBeforeInflating) {
  const std::string poses = test::NpyHeader("<f8", "(2000000, 156)");
  const std::string path = Write(
      "huge-poses.npz",
      test::ZipOf({test::DeflatedZerosMember("poses", poses, kIssueFrames * 1248),
                   test::DeflatedZerosMember("trans", test::NpyHeader("<f8", "(10, 3)"), 240)}));
  EXPECT_LT(std::filesystem::file_size(path), 20u << 20);  // 16 MB stand for 2.5 GB
  for (const std::string& e :
       {ErrorOf([&] { LoadAmass(path); }), ErrorOf([&] { ReadNpz(path); })}) {
    EXPECT_HAS(e, path + ":poses.npy: the member inflates to 2496000128 bytes");
    EXPECT_HAS(e, "more than the limit of 512 MiB");
  }
}

TEST(InputLimits, AmassShapesAreCheckedBeforeInflating) {
  // 374 MB of poses (under the limit) beside 10 frames of trans: refused from the headers.
  const std::string path = Write(
      "mismatch.npz",
      test::ZipOf({test::DeflatedZerosMember("poses", test::NpyHeader("<f8", "(300000, 156)"),
                                             300000ull * 1248),
                   test::DeflatedZerosMember("trans", test::NpyHeader("<f8", "(10, 3)"), 240),
                   test::DeflatedZerosMember("mocap_framerate", test::NpyHeader("<f8", "()"), 8)}));
  const std::string e = ErrorOf([&] { LoadAmass(path); });
  EXPECT_HAS(e, path + ":trans: expected shape (300000, 3) to match poses, found (10, 3)");
  // A frame rate of a million values is refused from its header too.
  const std::string fps = Write(
      "fps.npz",
      test::ZipOf({test::DeflatedZerosMember("poses", test::NpyHeader("<f8", "(2, 156)"), 2496),
                   test::DeflatedZerosMember("trans", test::NpyHeader("<f8", "(2, 3)"), 48),
                   test::DeflatedZerosMember("mocap_framerate",
                                             test::NpyHeader("<f8", "(1000000,)"), 8000000)}));
  EXPECT_HAS(ErrorOf([&] { LoadAmass(fps); }),
             fps + ":mocap_framerate: expected a single value, found shape (1000000,)");
}

TEST(InputLimits, NpzDirectoryAndHeadersAreCheckedAgainstEachOther) {
  // A header whose shape needs more than the member holds.
  const std::string h = test::NpyHeader("<f8", "(1000000,)");
  const std::string stored = h + std::string(16, '\0');
  const std::string shorter =
      Write("shorter.npz", test::ZipOf({{"a.npy", 0, stored, test::Crc32(stored),
                                         static_cast<std::uint32_t>(stored.size())}}));
  EXPECT_HAS(ErrorOf([&] { ReadNpz(shorter); }),
             shorter +
                 ":a.npy: data shorter than the shape says: shape (1000000,) of '<f8' needs "
                 "8000000 bytes, the file has 16");
  // A header length of 0 (the dict ends before the 12 bytes read first).
  const std::string empty = std::string("\x93NUMPY\x01\x00\x00\x00", 10) + std::string(8, '\0');
  const std::string no_dict =
      Write("no-dict.npz", test::ZipOf({{"a.npy", 0, empty, test::Crc32(empty),
                                         static_cast<std::uint32_t>(empty.size())}}));
  EXPECT_HAS(ErrorOf([&] { ReadNpz(no_dict); }), no_dict + ":a.npy: malformed .npy header");
  // A directory that states more than deflate can make of the compressed bytes.
  test::ZipMember bomb = test::DeflatedZerosMember("a", test::NpyHeader("<f8", "(2,)"), 16);
  bomb.size = 300u << 20;
  const std::string lying = Write("lying.npz", test::ZipOf({bomb}));
  EXPECT_HAS(ErrorOf([&] { ReadNpz(lying); }), lying + ":a.npy: corrupt zip: ");
  EXPECT_HAS(ErrorOf([&] { ReadNpz(lying); }), "cannot inflate to the 314572800 bytes");
  // A stored member said to be larger than it is.
  const std::string stored2 = test::NpyHeader("<f8", "(2,)") + std::string(16, '\0');
  const std::string grown =
      Write("grown.npz", test::ZipOf({{"a.npy", 0, stored2, test::Crc32(stored2), 1u << 20}}));
  EXPECT_HAS(ErrorOf([&] { ReadNpz(grown); }), grown + ":a.npy: corrupt zip: a stored member");
  // Two members under the limit each, over it together (312 MB + 312 MB).
  const std::string h2 = test::NpyHeader("<f8", "(250000, 156)");
  const std::string two =
      Write("two.npz", test::ZipOf({test::DeflatedZerosMember("a", h2, 250000ull * 1248),
                                    test::DeflatedZerosMember("b", h2, 250000ull * 1248)}));
  EXPECT_HAS(ErrorOf([&] { ReadNpz(two); }),
             two +
                 ": the members read inflate to 624000256 bytes (595.1 MiB), more than the "
                 "limit of 512 MiB");
}

TEST(InputLimits, HonestNpzOfTheFixturesReads) {
  const std::string path = Write(
      "honest.npz",
      test::ZipOf(
          {test::DeflatedZerosMember("poses", test::NpyHeader("<f8", "(1000, 156)"), 1000 * 1248),
           test::DeflatedZerosMember("trans", test::NpyHeader("<f4", "(1000, 3)"), 12000)}));
  NpzReader reader(path);
  ASSERT_NE(reader.Header("poses"), nullptr);
  EXPECT_EQ(reader.Header("poses")->shape, (std::vector<std::size_t>{1000, 156}));
  EXPECT_TRUE(reader.Header("poses")->data.empty());  // a header, nothing inflated
  EXPECT_EQ(reader.Header("none"), nullptr);
  const NpzArchive all = ReadNpz(path);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all.at("trans").ToDoubles(), std::vector<double>(3000, 0.0));
  EXPECT_EQ(all.at("poses").data.size(), 1000u * 1248);
}

TEST(InputLimits, NpyFileOverTheLimitIsRefusedBeforeReading) {
  const std::string path =
      WriteSparse("huge.npy", test::NpyHeader("<f8", "(80000000,)"), 128 + 640000000ull);
  EXPECT_HAS(ErrorOf([&] { ReadNpy(path); }),
             path + ": the file is 640000128 bytes (610.4 MiB), more than the limit of 512 MiB");
}

TEST(InputLimits, SafetensorsOverTheLimitIsRefusedBeforeReading) {
  const std::string json =
      R"({"w":{"dtype":"F32","shape":[160000000],"data_offsets":[0,640000000]}})";
  std::string bytes(8, '\0');
  bytes[0] = static_cast<char>(json.size());
  bytes += json;
  const std::string path = WriteSparse("huge.safetensors", bytes, bytes.size() + 640000000ull);
  EXPECT_HAS(ErrorOf([&] { SafeTensors::Load(path); }),
             path + ": the file is " + std::to_string(bytes.size() + 640000000ull) +
                 " bytes (610.4 MiB), more than the limit of 512 MiB");
  // The same header in a file without its data: refused from the header, nothing allocated.
  const std::string small = Write("short.safetensors", bytes);
  EXPECT_HAS(ErrorOf([&] { SafeTensors::Load(small); }), "truncated: its data ends at byte");
  // A header of 1.1 million values (2.2 MB, some 40 MB parsed) is refused while it is parsed.
  std::string values = R"({"a":[0)";
  for (int i = 0; i < 1100000; ++i) values += ",0";
  values += "]}";
  std::string many(8, '\0');
  for (int i = 0; i < 8; ++i) many[i] = static_cast<char>((values.size() >> (8 * i)) & 0xFF);
  const std::string many_path = Write("many.safetensors", many + values);
  EXPECT_HAS(ErrorOf([&] { SafeTensors::Load(many_path); }),
             many_path + ": the JSON header holds more than 1048576 values");
  EXPECT_HAS(ErrorOf([&] { CheckGltf(values, "many.gltf"); }),
             "many.gltf: the JSON header holds more than 1048576 values");
  // A header read first, then the data: an honest file loads as before.
  SafeTensorsWriter w;
  const std::vector<float> v = {1, 2, 3};
  w.Add("v", {3}, v.data());
  const std::string ok = test::ScratchDir() / "ok.safetensors";
  w.Write(ok);
  EXPECT_EQ(SafeTensors::Load(ok).Floats("v", {3}), v);
}

// A .glb of a JSON chunk and a BIN chunk of `bin` bytes.
std::string Glb(const std::string& json_text, std::size_t bin) {
  std::string text = json_text;
  while (text.size() % 4) text.push_back(' ');
  const auto u32 = [](std::string* s, std::size_t v) {
    for (int i = 0; i < 4; ++i) s->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  };
  std::string out = "glTF";
  u32(&out, 2);
  u32(&out, 12 + 8 + text.size() + 8 + bin);
  u32(&out, text.size());
  out += "JSON" + text;
  u32(&out, bin);
  out += std::string("BIN\0", 4) + std::string(bin, '\0');
  return out;
}

TEST(InputLimits, GltfStatedSizesAreChecked) {
  // The writer's files pass.
  const Motion m = test::Walk(30);
  EXPECT_NO_THROW(CheckGltf(FormatGlb(m), "walk.glb"));
  EXPECT_NO_THROW(CheckGltf(FormatGltf(m), "walk.gltf"));
  const std::string buf = R"("buffers":[{"byteLength":16}],)";
  const std::string view = R"("bufferViews":[{"buffer":0,"byteLength":16}],)";
  const struct {
    std::string bytes, message;
  } cases[] = {
      {Glb(R"({"buffers":[{"byteLength":4000000000}]})", 16),
       "buffer 0: claims 4000000000 bytes (3814.7 MiB), more than the limit of 512 MiB"},
      {Glb("{" + buf + R"("accessors":[{"componentType":5126,"type":"MAT4","count":1000000000}]})",
           16),
       "the accessors need 64000000000 bytes (61035.2 MiB), more than the limit of 512 MiB"},
      {Glb(R"({"buffers":[{"byteLength":1000}]})", 16),
       "buffer 0 claims 1000 bytes, its source holds 16"},
      {Glb("{" + buf + R"("bufferViews":[{"buffer":0,"byteOffset":8,"byteLength":16}]})", 16),
       "bufferView 0 (bytes 8 + 16) lies outside its buffer of 16"},
      {Glb("{" + buf + view +
               R"("accessors":[{"bufferView":0,"componentType":5126,"type":"VEC3","count":2}]})",
           16),
       "accessor 0 needs 24 bytes of bufferView 0, which holds 16"},
      {Glb(R"({"buffers":[{"byteLength":16,"uri":"model.bin"}]})", 16),
       "only base64 data: URIs are read"},
      {R"({"buffers":[{"byteLength":4,"uri":"data:application/octet-stream;base64,AAA="}]})",
       "buffer 0 claims 4 bytes, its source holds 2"},
      {"BVH\n", "not a glTF file"},
      {Glb("{}", 16).substr(0, 28), "the .glb header says 48 bytes, the file has 28"},
      {Glb("{}", 16).replace(8, 1, 1, '\x14'), "the .glb header says 20 bytes, the file has 48"},
  };
  for (const auto& c : cases) EXPECT_HAS(ErrorOf([&] { CheckGltf(c.bytes, "t.glb"); }), c.message);
  // The base64 length of a data: URI counts what it decodes to.
  EXPECT_NO_THROW(CheckGltf(
      R"({"buffers":[{"byteLength":2,"uri":"data:application/octet-stream;base64,AAA="}]})", "t"));
  const std::string sparse = WriteSparse("huge.glb", Glb("{}", 0), 600u << 20);
  EXPECT_HAS(ErrorOf([&] { ReadGltfFile(sparse); }),
             sparse + ": the file is 629145600 bytes (600 MiB), more than the limit of 512 MiB");
}

}  // namespace
}  // namespace ap
