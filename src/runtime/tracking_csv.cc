// The tracking CSV format; see tracking_csv.h.
#include "runtime/tracking_csv.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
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
}  // namespace

TrackingData ParseTrackingCsv(std::string_view text, const std::string& name) {
  TrackingData d;
  int columns = 0;
  std::size_t line_no = 0, pos = 0;
  bool first = true;
  std::vector<double> v;
  // One allocation for the frames (at most one per line), not a doubling vector's 2x peak.
  const std::size_t lines =
      static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n')) + 1;
  d.frames.reserve(std::min(lines, kMaxTrackingFrames));
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
    if (line.empty() || line.front() == '#') continue;
    const char c = line.front();
    const bool numeric = (c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.';
    if (first && !numeric) {  // header
      first = false;
      continue;
    }
    first = false;
    v.clear();
    std::size_t f0 = 0;
    while (true) {
      const std::size_t comma = line.find(',', f0);
      const std::string_view field =
          line.substr(f0, comma == std::string_view::npos ? line.npos : comma - f0);
      double x;
      if (!ParseField(field, &x))
        throw Error(name + ":" + std::to_string(line_no) + ": bad number '" + Printable(field) +
                    "' in column " + std::to_string(v.size() + 1));
      v.push_back(x);
      if (comma == std::string_view::npos) break;
      f0 = comma + 1;
    }
    if (columns == 0) {
      if (v.size() != 22 && v.size() != 29)
        throw Error(name + ":" + std::to_string(line_no) + ": " + std::to_string(v.size()) +
                    " columns; want 22 (time + 3 trackers x 7) or 29 (4 trackers)");
      columns = static_cast<int>(v.size());
      d.num_trackers = (columns - 1) / 7;
    } else if (static_cast<int>(v.size()) != columns) {
      throw Error(name + ":" + std::to_string(line_no) + ": " + std::to_string(v.size()) +
                  " columns, but the first frame had " + std::to_string(columns));
    }
    if (!std::isfinite(v[0]))
      throw Error(name + ":" + std::to_string(line_no) + ": the time is missing");
    if (d.frames.size() == kMaxTrackingFrames)
      throw Error(name + ":" + std::to_string(line_no) + ": more than " +
                  std::to_string(kMaxTrackingFrames) + " frames (split the recording)");
    TrackerFrame f;
    f.time = v[0];
    for (int i = 0; i < d.num_trackers; ++i) {
      const double* t = &v[1 + 7 * i];
      f.trackers[i].position = Vec3(t[0], t[1], t[2]);
      f.trackers[i].rotation = Quat(t[3], t[4], t[5], t[6]);
      bool finite = true;
      for (int k = 0; k < 7; ++k) finite = finite && std::isfinite(t[k]);
      f.trackers[i].valid = finite;
    }
    d.frames.push_back(f);
  }
  if (d.frames.empty()) throw Error(name + ": no frames");
  return d;
}

TrackingData ReadTrackingCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw Error(path + ": cannot open tracking file");
  // Read in place (no second copy of the text); a file larger than kMaxTrackingFrames lines of
  // 1 KB cannot be valid.
  const std::streamoff size = in.tellg();
  if (size < 0) throw Error(path + ": cannot read tracking file");
  if (static_cast<std::uint64_t>(size) > 1024ull * kMaxTrackingFrames)
    throw Error(path + ": " + std::to_string(size) +
                " bytes: too large for a tracking file (at most " +
                std::to_string(kMaxTrackingFrames) + " frames)");
  std::string text(static_cast<std::size_t>(size), '\0');
  in.seekg(0);
  if (!in.read(text.data(), size)) throw Error(path + ": cannot read tracking file");
  return ParseTrackingCsv(text, path);
}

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
