// The peak memory of the tool's error path on files that claim huge payloads (core/input_limits.h,
// docs/formats.md "Input limits"): each command is run under /usr/bin/time and must refuse the
// file with a message naming it, and the size and the limit, within 100 MB. Issue 33's .npz
// (poses claiming 2000000 x 156 float64 of deflated zeros) peaked at 4.88 GB in inspect.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "../container_fixtures.h"
#include "../run_command.h"

namespace {

using ap::test::TempDir;

constexpr long kMaxPeakKb = 100 * 1024;

struct Peak {
  ap::test::CommandResult result;
  long kb = -1;  // the command's peak RSS
};

// `avatarposer args` under /usr/bin/time, its peak RSS read from the -o file.
Peak RunMeasured(const TempDir& dir, const std::string& args) {
  const std::string rss = dir / "rss";
  Peak p;
  p.result = ap::test::RunCommand("/usr/bin/time -f peak_kb=%M -o '" + rss +
                                  "' '" AP_BIN_DIR "/avatarposer' " + args + " 2>&1");
  // time writes "Command exited with non-zero status 1" first when the command fails.
  const std::string text = ap::test::Slurp(rss);
  const std::size_t at = text.find("peak_kb=");
  if (at != std::string::npos) p.kb = std::stol(text.substr(at + 8));
  return p;
}

void ExpectRefusedWithin(const TempDir& dir, const std::string& args, const std::string& message) {
  const Peak p = RunMeasured(dir, args);
  EXPECT_EQ(p.result.exit_code, 1) << args << "\n" << p.result.output;
  EXPECT_NE(p.result.output.find(message), std::string::npos) << args << "\n" << p.result.output;
  EXPECT_GT(p.kb, 0) << args;
  EXPECT_LT(p.kb, kMaxPeakKb) << args << ": peak RSS " << p.kb << " KB";
  std::printf("peak RSS of `avatarposer %s`: %.1f MB\n", args.c_str(),
              static_cast<double>(p.kb) / 1024);
}

std::string Write(const TempDir& dir, const std::string& name, const std::string& bytes,
                  std::uint64_t size = 0) {
  const std::string path = dir / name;
  std::ofstream(path, std::ios::binary) << bytes;
  if (size > 0) std::filesystem::resize_file(path, size);  // a hole: no disk, no memory
  return path;
}

TEST(InputLimitsPeak, IssueNpzIsRefusedByInspectAndPrepare) {
  const TempDir dir("ap_limits");
  const std::string path = Write(
      dir, "huge-poses.npz",
      ap::test::ZipOf(
          {ap::test::DeflatedZerosMember("poses", ap::test::NpyHeader("<f8", "(2000000, 156)"),
                                         2496000000ull),
           ap::test::DeflatedZerosMember("trans", ap::test::NpyHeader("<f8", "(10, 3)"), 240)}));
  const std::string message =
      path +
      ":poses.npy: the member inflates to 2496000128 bytes (2380.4 MiB), more than the "
      "limit of 512 MiB";
  ExpectRefusedWithin(dir, "inspect '" + path + "'", message);
  ExpectRefusedWithin(
      dir, "prepare --source amass --no-progress '" + path + "' --out '" + (dir / "out.apds") + "'",
      message);
  // Under the limit (374 MB of poses), but beside 10 frames of trans: refused from the headers.
  const std::string mismatch = Write(
      dir, "mismatch.npz",
      ap::test::ZipOf(
          {ap::test::DeflatedZerosMember("poses", ap::test::NpyHeader("<f8", "(300000, 156)"),
                                         374400000),
           ap::test::DeflatedZerosMember("trans", ap::test::NpyHeader("<f8", "(10, 3)"), 240)}));
  ExpectRefusedWithin(dir, "inspect '" + mismatch + "'",
                      mismatch + ":trans: expected shape (300000, 3) to match poses");
}

TEST(InputLimitsPeak, GlbIsRefusedByView) {
  const TempDir dir("ap_limits");
  const std::string page = dir / "page.html";
  // 600 MB (a hole after a .glb header): refused before it is read.
  const std::string big = Write(dir, "big.glb", "glTF", 600u << 20);
  ExpectRefusedWithin(dir, "view '" + big + "' --out '" + page + "'",
                      big + ": the file is 629145600 bytes (600 MiB), more than the limit");
  // 100 bytes whose accessor (no bufferView: zeros the loader would allocate) needs 64 GB.
  std::string json =
      R"({"asset":{"version":"2.0"},"accessors":[{"componentType":5126,"type":"MAT4",)"
      R"("count":1000000000}]})";
  while (json.size() % 4) json.push_back(' ');
  std::string glb = "glTF";
  const auto u32 = [&glb](std::size_t v) {
    for (int i = 0; i < 4; ++i) glb.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  };
  u32(2);
  u32(20 + json.size());
  u32(json.size());
  glb += "JSON" + json;
  const std::string bomb = Write(dir, "bomb.glb", glb);
  ExpectRefusedWithin(dir, "view '" + bomb + "' --out '" + page + "'",
                      bomb + ": the accessors need 64000000000 bytes");
  EXPECT_FALSE(std::filesystem::exists(page));
}

TEST(InputLimitsPeak, SafetensorsIsRefusedBySeal) {
  const TempDir dir("ap_limits");
  const std::string json =
      R"({"w":{"dtype":"F32","shape":[160000000],"data_offsets":[0,640000000]}})";
  std::string bytes(8, '\0');
  bytes[0] = static_cast<char>(json.size());
  const std::string path =
      Write(dir, "huge.safetensors", bytes + json, 8 + json.size() + 640000000ull);
  ExpectRefusedWithin(dir, "seal '" + path + "' --out '" + (dir / "out.safetensors") + "'",
                      path + ": the file is");
  // A header length of 64 MiB (the reference implementation allows 100) in a 65 MiB file.
  std::string len(8, '\0');
  len[3] = 4;  // 4 << 24
  const std::string header = Write(dir, "header.safetensors", len, 65u << 20);
  ExpectRefusedWithin(dir, "seal '" + header + "' --out '" + (dir / "out.safetensors") + "'",
                      header +
                          ": the header length is implausibly large: 67108864 bytes (64 MiB), "
                          "more than the limit of 16 MiB");
}

TEST(InputLimitsPeak, ApdsHeaderIsRefusedByEval) {
  const TempDir dir("ap_limits");
  // A header length of 1 GiB (the old bound) in a 1.1 GB file of zeros: refused at 16 MiB.
  std::string bytes = "APDSET01";
  const std::uint64_t len = std::uint64_t(1) << 30;
  for (int i = 0; i < 8; ++i) bytes.push_back(static_cast<char>((len >> (8 * i)) & 0xFF));
  const std::string path = Write(dir, "huge-header.apds", bytes, (std::uint64_t(11) << 30) / 10);
  ExpectRefusedWithin(dir, "eval --method ik-only --data '" + path + "'",
                      path +
                          ": the dataset header claims 1073741824 bytes (1024 MiB), more than "
                          "the limit of 16 MiB");
}

}  // namespace
