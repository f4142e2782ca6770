// Atomic file writes; see atomic_file.h.
#include "core/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <vector>

#include "core/error.h"

namespace ap {

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  if (path_.empty()) throw Error("cannot write: empty path");
  const std::string tmpl = path_ + ".tmp-XXXXXX";
  std::vector<char> name(tmpl.begin(), tmpl.end());
  name.push_back('\0');
  fd_ = ::mkstemp(name.data());
  if (fd_ < 0)
    throw Error(path_ +
                ": cannot write (creating a temporary file failed: " + std::strerror(errno) + ")");
  tmp_ = name.data();
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!tmp_.empty()) ::unlink(tmp_.c_str());
}

void AtomicFile::Fail(const char* what, int err) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  ::unlink(tmp_.c_str());
  tmp_.clear();
  throw Error(path_ + ": cannot write (" + what + ": " + std::strerror(err) + ")");
}

void AtomicFile::Write(const void* data, std::size_t size) {
  if (fd_ < 0) throw Error(path_ + ": cannot write (the file was already committed or failed)");
  const char* p = static_cast<const char*>(data);
  std::size_t done = 0;
  while (done < size) {
    const ssize_t w = ::write(fd_, p + done, size - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      Fail("write", errno);
    }
    done += static_cast<std::size_t>(w);
  }
}

void AtomicFile::Commit() {
  if (fd_ < 0) throw Error(path_ + ": cannot write (the file was already committed or failed)");
  if (::fchmod(fd_, 0644) != 0) Fail("chmod", errno);
  if (::fsync(fd_) != 0) Fail("fsync", errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) Fail("close", errno);
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) Fail("rename", errno);
  tmp_.clear();
}

void WriteFileAtomic(const std::string& path, std::string_view bytes) {
  AtomicFile f(path);
  f.Write(bytes);
  f.Commit();
}

}  // namespace ap
