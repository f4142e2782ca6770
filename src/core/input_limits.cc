// Input size limits; see input_limits.h.
#include "core/input_limits.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "core/error.h"

namespace ap {
namespace {

std::string MiB(std::uint64_t bytes) {
  char buf[32];
  std::snprintf(buf, sizeof buf, bytes % (1u << 20) == 0 ? "%.0f MiB" : "%.1f MiB",
                static_cast<double>(bytes) / (1u << 20));
  return buf;
}

}  // namespace

void CheckInputSize(const std::string& where, const std::string& what, std::uint64_t claimed,
                    std::uint64_t limit) {
  if (claimed <= limit) return;
  throw Error(where + ": " + what + " " + std::to_string(claimed) + " bytes (" + MiB(claimed) +
              "), more than the limit of " + MiB(limit));
}

std::uint64_t CheckFileSize(const std::string& path, std::uint64_t limit) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw Error(path + ": cannot open: " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) return 0;
  const auto size = static_cast<std::uint64_t>(st.st_size);
  CheckInputSize(path, "the file is", size, limit);
  return size;
}

}  // namespace ap
