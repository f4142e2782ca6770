// Test helpers for files, shared by every test directory (they need no project library): a
// temporary folder removed with everything in it, and a file's bytes.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace ap::test {

// A fresh folder `prefix`_PID_N under `base` (the system temp dir unless a test needs another
// place, such as tmpfs), removed with everything in it at destruction, also after a test made it
// read-only.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "ap_test",
                   const std::filesystem::path& base = std::filesystem::temp_directory_path()) {
    static int counter = 0;
    path_ = (base / (prefix + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++)))
                .string();
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::permissions(path_, std::filesystem::perms::owner_all,
                                 std::filesystem::perm_options::add, ec);
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// This process's scratch folder, made at first use and removed with everything in it when the
// process exits: for the files a test binary writes under fixed names (CTest runs each test in a
// process of its own, so parallel tests do not share one).
inline const TempDir& ScratchDir() {
  static const TempDir dir("ap_scratch");
  return dir;
}

// The bytes of a file ("" when it cannot be read).
inline std::string Slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace ap::test
