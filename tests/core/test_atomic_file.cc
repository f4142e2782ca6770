// Atomic writes: the file appears whole, replaces an old one, and a failed or abandoned write
// leaves the old file and no temporary behind.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"

namespace ap {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::path(::testing::TempDir()) / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(AtomicFile, WritesAndReplacesWithMode0644) {
  const fs::path dir = FreshDir("atomic-write");
  const std::string path = (dir / "a.txt").string();
  WriteFileAtomic(path, "first");
  EXPECT_EQ(Slurp(path), "first");
  AtomicFile f(path);
  f.Write("sec", 3);
  f.Write(std::string_view("ond"));
  EXPECT_EQ(Slurp(path), "first");  // not replaced before Commit
  f.Commit();
  EXPECT_EQ(Slurp(path), "second");
  struct stat st;
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0644u);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
  EXPECT_THROW(f.Write("x", 1), Error);  // committed
}

TEST(AtomicFile, AbandonedWriteKeepsTheOldFileAndLeavesNoTemporary) {
  const fs::path dir = FreshDir("atomic-abandon");
  const std::string path = (dir / "a.txt").string();
  WriteFileAtomic(path, "old");
  {
    AtomicFile f(path);
    f.Write("new and longer", 14);
  }  // no Commit: as when an exception leaves the writer
  EXPECT_EQ(Slurp(path), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(AtomicFile, ErrorsNameThePath) {
  try {
    WriteFileAtomic("/nonexistent-dir/x.txt", "x");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent-dir/x.txt"), std::string::npos) << e.what();
  }
  EXPECT_THROW(WriteFileAtomic("", "x"), Error);
  const fs::path dir = FreshDir("atomic-dir-target");  // renaming a file over a folder fails
  fs::create_directories(dir / "sub");
  EXPECT_THROW(WriteFileAtomic((dir / "sub").string(), "x"), Error);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

}  // namespace
}  // namespace ap
