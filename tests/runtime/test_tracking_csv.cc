// The tracking CSV: parse, lost trackers, round trip, and errors with line numbers.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "../file_fixtures.h"
#include "core/error.h"
#include "runtime/tracking_csv.h"

namespace ap {
namespace {

const char* kGood =
    "time,head_px,...\n"
    "# a comment\n"
    "0.0, 0,1.6,0, 1,0,0,0, 0.2,1.1,0.3, 1,0,0,0, -0.2,1.1,0.3, 1,0,0,0\n"
    "0.0111,0,1.6,0.01,1,0,0,0,0.2,1.1,0.3,0.7071068,0.7071068,0,0,nan,,,,,,\r\n";

TEST(TrackingCsv, ParsesFramesAndLostTrackers) {
  const TrackingData d = ParseTrackingCsv(kGood, "t.csv");
  EXPECT_EQ(d.num_trackers, 3);
  ASSERT_EQ(d.frames.size(), 2u);
  EXPECT_DOUBLE_EQ(d.frames[1].time, 0.0111);
  EXPECT_DOUBLE_EQ(d.frames[1].trackers[0].position.z(), 0.01);
  EXPECT_NEAR(d.frames[1].trackers[1].rotation.x(), 0.7071068, 1e-12);
  EXPECT_TRUE(d.frames[1].trackers[1].valid);
  EXPECT_FALSE(d.frames[1].trackers[2].valid);
  const TrackingData e = ParseTrackingCsv(FormatTrackingCsv(d), "again");
  ASSERT_EQ(e.frames.size(), 2u);
  EXPECT_NEAR(e.frames[1].trackers[1].position.x(), 0.2, 1e-7);
  EXPECT_FALSE(e.frames[1].trackers[2].valid);
}

TEST(TrackingCsv, ErrorsSayLineAndColumn) {
  auto message = [](const std::string& text) {
    try {
      ParseTrackingCsv(text, "t.csv");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("0,1,2\n").find("t.csv:1: 3 columns"), std::string::npos);
  const std::string row = "0,0,1.6,0,1,0,0,0,0.2,1.1,0.3,1,0,0,0,-0.2,1.1,0.3,1,0,0,0\n";
  EXPECT_NE(message(row + "1,2\n").find("t.csv:2: 2 columns, but the first frame had 22"),
            std::string::npos);
  EXPECT_NE(message(row + "0.1,x" + row.substr(1)).find("t.csv:2: bad number 'x' in column 2"),
            std::string::npos);
  EXPECT_NE(message("h\n# only a header\n").find("no frames"), std::string::npos);
  EXPECT_NE(message(row + ",0,1.6,0,1,0,0,0,0.2,1.1,0.3,1,0,0,0,-0.2,1.1,0.3,1,0,0,0\n")
                .find("time is missing"),
            std::string::npos);
  EXPECT_THROW(ReadTrackingCsv("/nonexistent/x.csv"), Error);
  // Binary garbage is quoted with its control characters escaped, and cut short.
  const std::string garbage = message(row + "0.1,\x01\x1b[2J" + std::string(200, 'z') + "\n");
  EXPECT_NE(garbage.find("bad number '\\x01\\x1b[2Jzzz"), std::string::npos) << garbage;
  EXPECT_EQ(garbage.find('\x1b'), std::string::npos);
  EXPECT_LT(garbage.size(), 120u);
}

TEST(TrackingCsv, HowMuchAFileMayHold) {
  // More frames than kMaxTrackingFrames: an error naming the line, not gigabytes of frames.
  const std::string row = "0,0,1.6,0,1,0,0,0,0.2,1.1,0.3,1,0,0,0,-0.2,1.1,0.3,1,0,0,0\n";
  std::string text;
  text.reserve(row.size() * (kMaxTrackingFrames + 1));
  for (std::size_t i = 0; i <= kMaxTrackingFrames; ++i) text += row;
  try {
    ParseTrackingCsv(text, "long.csv");
    ADD_FAILURE() << "accepted " << kMaxTrackingFrames + 1 << " frames";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("long.csv:1000001: more than 1000000 frames"),
              std::string::npos)
        << e.what();
  }
  // A file too large to be valid is refused before it is read (a sparse 1.1 GB file).
  const std::string big = test::ScratchDir() / "ap_big_tracking.csv";
  FILE* f = std::fopen(big.c_str(), "w");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fseek(f, 1100L * 1000 * 1000, SEEK_SET), 0);
  std::fputc('\n', f);
  std::fclose(f);
  try {
    ReadTrackingCsv(big);
    ADD_FAILURE() << "read a 1.1 GB tracking file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("too large for a tracking file"), std::string::npos)
        << e.what();
  }
  std::remove(big.c_str());
}

}  // namespace
}  // namespace ap
