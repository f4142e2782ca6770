// The tracking CSV format; see tracking_csv.h.
#include "runtime/tracking_csv.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "runtime/parse_double.h"

namespace ap {

namespace {
bool ParseField(std::string_view s, double* out) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  if (s.empty() || s == "nan" || s == "NaN" || s == "NAN") {
    *out = std::numeric_limits<double>::quiet_NaN();
    return true;
  }
  if (s.front() == '+') s.remove_prefix(1);
  return ParseDouble(s, out);
}

// The rules of one line, shared by ParseTrackingCsv and TrackingCsvReader.
class LineParser {
 public:
  explicit LineParser(const std::string& name) : name_(name) {}
  // A frame into *f: true; false for an empty, comment or header line. Throws on a bad one.
  bool Parse(std::string_view line, std::size_t line_no, TrackerFrame* f) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
    if (line.empty() || line.front() == '#') return false;
    const char c = line.front();
    const bool numeric = (c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.';
    if (first_ && !numeric) {  // header
      first_ = false;
      return false;
    }
    first_ = false;
    v_.clear();
    std::size_t f0 = 0;
    while (true) {
      const std::size_t comma = line.find(',', f0);
      const std::string_view field =
          line.substr(f0, comma == std::string_view::npos ? line.npos : comma - f0);
      double x;
      if (!ParseField(field, &x))
        throw Error(Where(line_no) + "bad number '" + Printable(field) + "' in column " +
                    std::to_string(v_.size() + 1));
      v_.push_back(x);
      if (comma == std::string_view::npos) break;
      f0 = comma + 1;
    }
    if (columns_ == 0) {
      if (v_.size() != 22 && v_.size() != 29)
        throw Error(Where(line_no) + std::to_string(v_.size()) +
                    " columns; want 22 (time + 3 trackers x 7) or 29 (4 trackers)");
      columns_ = static_cast<int>(v_.size());
      num_trackers_ = (columns_ - 1) / 7;
    } else if (static_cast<int>(v_.size()) != columns_) {
      throw Error(Where(line_no) + std::to_string(v_.size()) +
                  " columns, but the first frame had " + std::to_string(columns_));
    }
    if (!std::isfinite(v_[0])) throw Error(Where(line_no) + "the time is missing");
    if (frames_ == kMaxTrackingFrames)
      throw Error(Where(line_no) + "more than " + std::to_string(kMaxTrackingFrames) +
                  " frames (split the recording)");
    ++frames_;
    *f = TrackerFrame{};
    f->time = v_[0];
    for (int i = 0; i < num_trackers_; ++i) {
      const double* t = &v_[1 + 7 * i];
      f->trackers[i].position = Vec3(t[0], t[1], t[2]);
      f->trackers[i].rotation = Quat(t[3], t[4], t[5], t[6]);
      bool finite = true;
      for (int k = 0; k < 7; ++k) finite = finite && std::isfinite(t[k]);
      f->trackers[i].valid = finite;
    }
    return true;
  }
  int num_trackers() const { return num_trackers_; }
  std::size_t frames() const { return frames_; }

 private:
  std::string Where(std::size_t line_no) const {
    return name_ + ":" + std::to_string(line_no) + ": ";
  }
  const std::string& name_;
  int columns_ = 0, num_trackers_ = 3;
  std::size_t frames_ = 0;
  bool first_ = true;
  std::vector<double> v_;
};

// A file larger than kMaxTrackingFrames lines of 1 KB cannot be valid.
void CheckFileSize(const std::string& path, std::uint64_t size) {
  if (size > 1024ull * kMaxTrackingFrames)
    throw Error(path + ": " + std::to_string(size) +
                " bytes: too large for a tracking file (at most " +
                std::to_string(kMaxTrackingFrames) + " frames)");
}

}  // namespace

TrackingData ParseTrackingCsv(std::string_view text, const std::string& name) {
  TrackingData d;
  LineParser parser(name);
  std::size_t line_no = 0, pos = 0;
  // One allocation for the frames (at most one per line), not a doubling vector's 2x peak.
  const std::size_t lines =
      static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n')) + 1;
  d.frames.reserve(std::min(lines, kMaxTrackingFrames));
  TrackerFrame f;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    if (parser.Parse(text.substr(pos, end - pos), ++line_no, &f)) d.frames.push_back(f);
    pos = end + 1;
  }
  if (d.frames.empty()) throw Error(name + ": no frames");
  d.num_trackers = parser.num_trackers();
  return d;
}

TrackingData ReadTrackingCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw Error(path + ": cannot open tracking file");
  // Read in place (no second copy of the text).
  const std::streamoff size = in.tellg();
  if (size < 0) throw Error(path + ": cannot read tracking file");
  CheckFileSize(path, static_cast<std::uint64_t>(size));
  std::string text(static_cast<std::size_t>(size), '\0');
  in.seekg(0);
  if (!in.read(text.data(), size)) throw Error(path + ": cannot read tracking file");
  return ParseTrackingCsv(text, path);
}

struct TrackingCsvReader::Impl {
  explicit Impl(const std::string& p) : path(p), parser(path) {}
  ~Impl() {
    if (fd >= 0) ::close(fd);
  }
  // The next line (without its newline) into *line; false at the end of the file.
  bool NextLine(std::string_view* line) {
    while (true) {
      const std::size_t nl = buf.find('\n', pos);
      if (nl != std::string::npos || eof) {
        if (pos >= buf.size()) return false;
        const std::size_t end = nl != std::string::npos ? nl : buf.size();
        *line = std::string_view(buf).substr(pos, end - pos);
        pos = end + 1;
        return true;
      }
      buf.erase(0, pos);
      pos = 0;
      if (buf.size() > kMaxLine)
        throw Error(path + ":" + std::to_string(line_no + 1) + ": a line longer than " +
                    std::to_string(kMaxLine) + " bytes");
      const std::size_t used = buf.size();
      buf.resize(used + kChunk);
      ssize_t r;
      do {
        r = ::read(fd, &buf[used], kChunk);
      } while (r < 0 && errno == EINTR);
      if (r < 0) throw Error(path + ": cannot read tracking file: " + std::strerror(errno));
      buf.resize(used + static_cast<std::size_t>(r));
      eof = r == 0;
    }
  }

  static constexpr std::size_t kChunk = 1 << 16, kMaxLine = 1 << 20;
  std::string path;
  LineParser parser;
  int fd = -1;
  std::string buf;      // bytes read and not yet parsed start at buf[pos]
  std::size_t pos = 0;  // (a line still being read lies at its end)
  std::size_t line_no = 0;
  bool eof = false;
};

TrackingCsvReader::TrackingCsvReader(const std::string& path)
    : impl_(std::make_unique<Impl>(path)) {
  impl_->fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (impl_->fd < 0) throw Error(path + ": cannot open tracking file");
  struct stat st {};
  if (::fstat(impl_->fd, &st) != 0 || S_ISDIR(st.st_mode))
    throw Error(path + ": cannot read tracking file");
  if (S_ISREG(st.st_mode)) CheckFileSize(path, static_cast<std::uint64_t>(st.st_size));
}

TrackingCsvReader::~TrackingCsvReader() = default;

bool TrackingCsvReader::Next(TrackerFrame* frame) {
  Impl& d = *impl_;
  std::string_view line;
  while (d.NextLine(&line))
    if (d.parser.Parse(line, ++d.line_no, frame)) return true;
  if (d.parser.frames() == 0) throw Error(d.path + ": no frames");
  return false;
}

int TrackingCsvReader::num_trackers() const { return impl_->parser.num_trackers(); }

std::string FormatTrackingCsv(const TrackingData& d) {
  static const char* names[4] = {"head", "lwrist", "rwrist", "pelvis"};
  std::string out = "time";
  for (int i = 0; i < d.num_trackers; ++i)
    for (const char* c : {"px", "py", "pz", "qw", "qx", "qy", "qz"})
      out += std::string(",") + names[i] + "_" + c;
  out += "\n";
  char buf[64];
  for (const TrackerFrame& f : d.frames) {
    std::snprintf(buf, sizeof buf, "%.6f", f.time);
    out += buf;
    for (int i = 0; i < d.num_trackers; ++i) {
      const TrackerSample& t = f.trackers[i];
      const double vals[7] = {t.position.x(), t.position.y(), t.position.z(), t.rotation.w(),
                              t.rotation.x(), t.rotation.y(), t.rotation.z()};
      for (double x : vals) {
        if (t.valid) {
          std::snprintf(buf, sizeof buf, ",%.7g", x);
          out += buf;
        } else {
          out += ",nan";
        }
      }
    }
    out += "\n";
  }
  return out;
}

}  // namespace ap
