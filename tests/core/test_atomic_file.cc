// Atomic writes: the file appears whole, replaces an old one, and a failed or abandoned write
// leaves the old file and no temporary behind; parents, permissions, links and ulimit -f.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "../motion_fixtures.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace ap {
namespace {

namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::path(test::ScratchDir().path()) / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(AtomicFile, WritesAndReplacesWithMode0644) {
  const fs::path dir = FreshDir("atomic-write");
  const std::string path = (dir / "a.txt").string();
  WriteFileAtomic(path, "first");
  EXPECT_EQ(ap::test::Slurp(path), "first");
  AtomicFile f(path);
  f.Write("sec", 3);
  f.Write(std::string_view("ond"));
  EXPECT_EQ(ap::test::Slurp(path), "first");  // not replaced before Commit
  f.Commit();
  EXPECT_EQ(ap::test::Slurp(path), "second");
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
  EXPECT_EQ(ap::test::Slurp(path), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(AtomicFile, ErrorsNameThePath) {
  const fs::path file_dir = FreshDir("atomic-file-parent");
  WriteFileAtomic((file_dir / "f").string(), "x");  // a file where a folder would have to be
  const std::string below = (file_dir / "f" / "x.txt").string();
  try {
    WriteFileAtomic(below, "x");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(below), std::string::npos) << e.what();
  }
  EXPECT_THROW(WriteFileAtomic("", "x"), Error);
  const fs::path dir = FreshDir("atomic-dir-target");  // renaming a file over a folder fails
  fs::create_directories(dir / "sub");
  EXPECT_THROW(WriteFileAtomic((dir / "sub").string(), "x"), Error);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

// One rule for every writer (issue 19): missing parents are an error, permissions are kept,
// links are written through.
TEST(AtomicFile, RefusesMissingParentsKeepsPermissionsAndWritesThroughLinks) {
  const fs::path dir = FreshDir("atomic-rules");
  const std::string nested = (dir / "a" / "b" / "out.txt").string();
  try {
    WriteFileAtomic(nested, "nested");
    ADD_FAILURE() << "created " << nested;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("a/b does not exist"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "a"));

  const std::string secret = (dir / "secret.txt").string();
  WriteFileAtomic(secret, "v1");
  ASSERT_EQ(::chmod(secret.c_str(), 0600), 0);
  WriteFileAtomic(secret, "v2");  // was turned into 0644
  struct stat st;
  ASSERT_EQ(::stat(secret.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(ap::test::Slurp(secret), "v2");

  const fs::path link = dir / "link.txt";
  fs::create_symlink("secret.txt", link);
  WriteFileAtomic(link.string(), "through the link");  // used to replace the link by a file
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(link)));
  EXPECT_EQ(ap::test::Slurp(secret), "through the link");
  ASSERT_EQ(::stat(secret.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  // Nothing else is left in the folder: secret.txt, link.txt.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);
}

// Past `ulimit -f` (RLIMIT_FSIZE) with SIGXFSZ ignored, as the tool does: an error, the old
// file intact and no temporary left (the process used to die of SIGXFSZ).
TEST(AtomicFile, AFileSizeLimitGivesAnErrorAndKeepsTheOldFile) {
  const fs::path dir = FreshDir("atomic-fsize");
  const std::string path = (dir / "out.bin").string();
  WriteFileAtomic(path, "old");
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    std::signal(SIGXFSZ, SIG_IGN);
    struct rlimit limit = {4096, 4096};
    if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(3);
    try {
      WriteFileAtomic(path, std::string(1 << 20, 'x'));
    } catch (const Error& e) {
      ::_exit(std::string(e.what()).find("File too large") != std::string::npos ? 0 : 4);
    }
    ::_exit(5);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_EQ(ap::test::Slurp(path), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(ReadFile, GivesTheBytesOrSaysWhyNot) {
  const fs::path dir = FreshDir("read_file");
  const std::string bytes("a\0b\nc\xff", 6);
  WriteFileAtomic((dir / "f.bin").string(), bytes);
  EXPECT_EQ(ReadFile((dir / "f.bin").string()), bytes);
  WriteFileAtomic((dir / "empty").string(), "");
  EXPECT_EQ(ReadFile((dir / "empty").string()), "");
  auto error = [](const std::string& path, const char* what) {
    try {
      ReadFile(path, what);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string missing = (dir / "missing.json").string();
  EXPECT_EQ(error(missing, "calibration file"),
            missing + ": cannot open the calibration file: No such file or directory");
  EXPECT_EQ(error(dir.string(), ""), dir.string() + ": cannot read: Is a directory");
}

}  // namespace
}  // namespace ap
