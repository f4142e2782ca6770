// The .apds reader's memory bound (docs/dataset-format.md, docs/formats.md "Input limits"): a
// header length over 16 MiB is refused from the length alone, before the header is copied or
// parsed, in a file long enough to hold it (a sparse one: no disk, no memory).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "../file_fixtures.h"
#include "core/error.h"
#include "offline/dataset.h"

namespace ap {
namespace {

std::string LoadError(const std::string& path) {
  try {
    Dataset::Load(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(DatasetLimits, AHeaderOver16MiBIsRefusedFromItsLength) {
  const auto write = [](const std::string& name, std::uint64_t header, std::uint64_t size) {
    std::string bytes = "APDSET01";
    for (int i = 0; i < 8; ++i) bytes.push_back(static_cast<char>((header >> (8 * i)) & 0xFF));
    const std::string path = test::ScratchDir() / name;
    std::ofstream(path, std::ios::binary) << bytes;
    std::filesystem::resize_file(path, size);
    return path;
  };
  const std::string big = write("big-header.apds", 64u << 20, 80u << 20);
  EXPECT_NE(
      LoadError(big).find(big + ": the dataset header claims 67108864 bytes (64 MiB), more than "
                                "the limit of 16 MiB"),
      std::string::npos)
      << LoadError(big);
  // At the limit the header is read (and these zeros are not JSON).
  const std::string at = write("limit-header.apds", 16u << 20, 17u << 20);
  EXPECT_NE(LoadError(at).find("bad dataset header"), std::string::npos) << LoadError(at);
}

}  // namespace
}  // namespace ap
