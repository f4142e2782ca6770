// Whole-file reads, and atomic file writes: the one implementation of each that the project
// uses. A read names the path and the reason when it fails (a folder, no permission).
// A write puts the bytes in a temporary file in the target's folder (so the final rename is
// atomic), flushes them to disk, and replaces the target only when everything was written. A
// failed write leaves an existing file untouched and removes the temporary. Errors are ap::Error
// naming the target path. The rules every output of the project follows: a missing parent folder
// is an error (a typo in a path never creates folders; the folders for outputs are made by the
// user); a file that is replaced keeps its permissions (a new one gets 0666 minus the umask); a
// symbolic link is written through (its target is replaced, the link stays); a write past
// `ulimit -f` fails with an error (EFBIG) where the process ignores SIGXFSZ, as the avatarposer
// tool does.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace ap {

// A file written in pieces (large outputs that should not be assembled in memory first):
//   AtomicFile f(path); f.Write(a, na); f.Write(b, nb); f.Commit();
// Destroying it without Commit (an exception on the way) discards the temporary.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);  // creates the temporary; throws when it cannot
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void Write(const void* data, std::size_t size);
  void Write(std::string_view bytes) { Write(bytes.data(), bytes.size()); }
  // Flushes, closes and renames the temporary over the target.
  void Commit();
  const std::string& path() const { return path_; }

 private:
  [[noreturn]] void Fail(const char* what, int err);
  std::string path_, target_, tmp_;  // target_: path_ with a symbolic link resolved
  int fd_ = -1;
  unsigned mode_ = 0644;
};

// The bytes of a file (a regular file, a pipe, /dev/stdin). `what` names the file in the error
// ("PATH: cannot open the calibration file: No such file or directory").
std::string ReadFile(const std::string& path, std::string_view what = "");

// The whole file at once.
void WriteFileAtomic(const std::string& path, std::string_view bytes);

}  // namespace ap
