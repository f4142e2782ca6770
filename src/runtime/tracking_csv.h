// The tracking CSV format of `avatarposer run` and `serve`: one line per frame,
//   time, then per tracker (head, left wrist, right wrist[, pelvis]) px py pz qw qx qy qz
// in seconds, metres and unit quaternions (w first), +Y up, right-handed. A first line that does
// not start with a number is a header; '#' starts a comment line; an empty field or "nan" marks
// a lost tracker. 22 columns for three trackers, 29 for four. docs/formats.md has an example.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "runtime/pose_engine.h"

namespace ap {

struct TrackingData {
  int num_trackers = 3;
  std::vector<TrackerFrame> frames;
};

// The most frames a file may hold (4.6 hours at 60 Hz); longer recordings are split.
constexpr std::size_t kMaxTrackingFrames = 1000000;

// Throws ap::Error "name:line: what is wrong" on malformed input, and for more than
// kMaxTrackingFrames frames.
TrackingData ParseTrackingCsv(std::string_view text, const std::string& name = "<memory>");
TrackingData ReadTrackingCsv(const std::string& path);
std::string FormatTrackingCsv(const TrackingData& data);

// A tracking CSV read frame by frame, for recordings too long to hold (`run`): the rules and
// errors of ReadTrackingCsv, with a block of the file in memory (lines of at most 1 MB).
class TrackingCsvReader {
 public:
  explicit TrackingCsvReader(const std::string& path);  // throws when it cannot open the file
  ~TrackingCsvReader();
  TrackingCsvReader(const TrackingCsvReader&) = delete;
  TrackingCsvReader& operator=(const TrackingCsvReader&) = delete;

  // The next frame into *frame; false after the last one (an error where there was none).
  bool Next(TrackerFrame* frame);
  // 3 or 4, known from the first frame on.
  int num_trackers() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ap
