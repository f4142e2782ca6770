// Atomic file writes; see atomic_file.h.
#include "core/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "core/error.h"

namespace ap {

namespace {

namespace fs = std::filesystem;

// The file to replace: a symbolic link's final target (written through; the link stays a link),
// else the path itself.
std::string ResolveTarget(const std::string& path) {
  std::error_code ec;
  if (!fs::is_symlink(fs::symlink_status(path, ec))) return path;
  const fs::path target = fs::weakly_canonical(path, ec);
  if (ec)
    throw Error(path + ": cannot write (resolving the symbolic link failed: " + ec.message() + ")");
  return target.string();
}

// The process's umask, read without changing it (umask(2) would, for every thread).
mode_t CurrentUmask() {
  std::ifstream in("/proc/self/status");
  std::string key;
  while (in >> key) {
    if (key == "Umask:") {
      unsigned mask = 022;
      in >> std::oct >> mask;
      return static_cast<mode_t>(mask & 0777);
    }
    in.ignore(1 << 20, '\n');
  }
  return 022;
}

}  // namespace

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  if (path_.empty()) throw Error("cannot write: empty path");
  target_ = ResolveTarget(path_);
  const fs::path parent = fs::path(target_).parent_path();
  std::error_code ec;
  if (!parent.empty() && !fs::is_directory(parent, ec))
    throw Error(path_ + ": cannot write (the folder " + parent.string() +
                (fs::exists(parent, ec) ? " is not a folder)" : " does not exist)"));
  struct stat st;
  mode_ = ::stat(target_.c_str(), &st) == 0 ? (st.st_mode & 07777) : (0666 & ~CurrentUmask());
  const std::string tmpl = target_ + ".tmp-XXXXXX";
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
  if (::fchmod(fd_, mode_) != 0) Fail("chmod", errno);
  if (::fsync(fd_) != 0) Fail("fsync", errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) Fail("close", errno);
  if (std::rename(tmp_.c_str(), target_.c_str()) != 0) Fail("rename", errno);
  tmp_.clear();
}

void WriteFileAtomic(const std::string& path, std::string_view bytes) {
  AtomicFile f(path);
  f.Write(bytes);
  f.Commit();
}

std::string ReadFile(const std::string& path, std::string_view what) {
  const std::string name = what.empty() ? std::string() : " the " + std::string(what);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(path + ": cannot open" + name + ": " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || S_ISDIR(st.st_mode)) {
    const int err = S_ISDIR(st.st_mode) ? EISDIR : errno;
    ::close(fd);
    throw Error(path + ": cannot read" + name + ": " + std::strerror(err));
  }
  std::string data;
  std::size_t size = S_ISREG(st.st_mode) ? static_cast<std::size_t>(st.st_size) : 0;
  data.resize(size + 1);
  std::size_t used = 0;
  while (true) {
    if (used == data.size()) data.resize(data.size() * 2 + 4096);
    const ssize_t r = ::read(fd, &data[used], data.size() - used);
    if (r < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      throw Error(path + ": cannot read" + name + ": " + std::strerror(err));
    }
    if (r == 0) break;
    used += static_cast<std::size_t>(r);
  }
  ::close(fd);
  data.resize(used);
  return data;
}

}  // namespace ap
