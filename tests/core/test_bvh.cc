// BVH reader and writer on hand-written files with known answers, malformed input, round trips
// and atomic writes.
#include "io/bvh.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "../motion_fixtures.h"
#include "core/error.h"

namespace ap {
namespace {

namespace fs = std::filesystem;

// A two-joint chain: a root with 6 channels and a child with 3, an End Site on the child.
const char* kChain = R"(HIERARCHY
ROOT root
{
	OFFSET 1 2 3
	CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
	JOINT child
	{
		OFFSET 0 10 0
		CHANNELS 3 Zrotation Xrotation Yrotation
		End Site
		{
			OFFSET 0 5 0
		}
	}
}
MOTION
Frames: 3
Frame Time: 0.04
0 0 0 0 0 0 0 0 0
10 20 30 90 0 0 0 0 0
1 2 3 0 0 0 90 90 0
)";

void ExpectVec(const Vec3& a, const Vec3& b, double tol = 1e-9) {
  EXPECT_NEAR(a.x(), b.x(), tol);
  EXPECT_NEAR(a.y(), b.y(), tol);
  EXPECT_NEAR(a.z(), b.z(), tol);
}

Mat3 Rot(char axis, double deg) {
  const int a = axis == 'X' ? 0 : axis == 'Y' ? 1 : 2;
  return Eigen::AngleAxisd(Deg2Rad(deg), Vec3::Unit(a)).toRotationMatrix();
}

// Max |a - b| over matching joints (by name) and frames, relative to the largest |a|.
double RelativeFkError(const Motion& a, const Motion& b) {
  EXPECT_EQ(a.num_frames, b.num_frames);
  EXPECT_EQ(a.num_joints(), b.num_joints());
  const std::vector<Vec3> pa = test::JointPositions(a), pb = test::JointPositions(b);
  double err = 0, size = 0;
  const std::size_t Ja = a.num_joints(), Jb = b.num_joints();
  for (std::size_t j = 0; j < Ja; ++j) {
    const int k = b.skeleton.Find(a.skeleton.names[j]);
    EXPECT_GE(k, 0) << a.skeleton.names[j];
    if (k < 0) return 1e9;
    for (std::size_t f = 0; f < a.num_frames && f < b.num_frames; ++f) {
      err = std::max(err, (pa[f * Ja + j] - pb[f * Jb + k]).norm());
      size = std::max(size, pa[f * Ja + j].norm());
    }
  }
  return err / std::max(size, 1e-12);
}

TEST(Bvh, TwoJointChainKnownAnswers) {
  const BvhFile b = ParseBvh(kChain);
  const Motion& m = b.motion;
  ASSERT_EQ(m.num_joints(), 2);
  EXPECT_EQ(m.skeleton.names[0], "root");
  EXPECT_EQ(m.skeleton.names[1], "child");
  EXPECT_EQ(m.skeleton.parents[0], -1);
  EXPECT_EQ(m.skeleton.parents[1], 0);
  ExpectVec(m.skeleton.offsets[0], Vec3(1, 2, 3));
  ExpectVec(m.skeleton.offsets[1], Vec3(0, 10, 0));
  EXPECT_EQ(m.num_frames, 3u);
  EXPECT_DOUBLE_EQ(b.header_frame_time, 0.04);
  EXPECT_DOUBLE_EQ(m.fps, 25.0);
  EXPECT_DOUBLE_EQ(m.duration(), 3 / 25.0);
  EXPECT_EQ(b.num_channels(), 9);
  ASSERT_EQ(b.joints.size(), 2u);
  EXPECT_EQ(b.joints[0].channels.size(), 6u);
  EXPECT_EQ(b.joints[0].channels[3], BvhChannel::kZrotation);
  EXPECT_FALSE(b.joints[0].has_end_site);
  EXPECT_TRUE(b.joints[1].has_end_site);
  ExpectVec(b.joints[1].end_site, Vec3(0, 5, 0));

  const std::vector<Vec3> p = test::JointPositions(m);
  // Frame 0: position channels replace the root OFFSET; the child sits 10 above.
  ExpectVec(p[0], Vec3(0, 0, 0));
  ExpectVec(p[1], Vec3(0, 10, 0));
  // Frame 1: root at (10,20,30) turned 90 degrees about Z: (0,10,0) -> (-10,0,0).
  ExpectVec(p[2], Vec3(10, 20, 30));
  ExpectVec(p[3], Vec3(0, 20, 30));
  // Frame 2: child rotation only moves the child's children, not the child.
  ExpectVec(p[4], Vec3(1, 2, 3));
  ExpectVec(p[5], Vec3(1, 12, 3));
  // Child rotation Z=90, X=90: R = Rz(90) Rx(90).
  EXPECT_TRUE(m.rotations[2 * 2 + 1].isApprox(Rot('Z', 90) * Rot('X', 90), 1e-12));
  // The translations of the child are its offset (no position channels).
  ExpectVec(m.translations[2 * 2 + 1], Vec3(0, 10, 0));
}

// The hierarchy of kChain with the child's channel line replaced.
std::string ChainWith(const std::string& child_channels, const std::string& frame) {
  return "HIERARCHY\nROOT root\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
         " JOINT child\n {\n  OFFSET 0 10 0\n  CHANNELS " +
         child_channels +
         "\n  JOINT tip\n  {\n   OFFSET 0 1 0\n   CHANNELS 0\n  }\n }\n}\nMOTION\nFrames: 1\n"
         "Frame Time: 0.01\n0 0 0 " +
         frame + "\n";
}

TEST(Bvh, ChannelOrdersAreIntrinsic) {
  const double a = 30, b = 45, c = 60;
  const char* orders[] = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"};
  for (const char* o : orders) {
    std::string ch = "3";
    for (int i = 0; i < 3; ++i) ch += std::string(" ") + o[i] + "rotation";
    const BvhFile f = ParseBvh(ChainWith(ch, "30 45 60"));
    const Mat3 expected = Rot(o[0], a) * Rot(o[1], b) * Rot(o[2], c);
    EXPECT_TRUE(f.motion.rotations[1].isApprox(expected, 1e-12)) << o;
    // The tip is child + R * (0,1,0).
    const std::vector<Vec3> p = test::JointPositions(f.motion);
    ExpectVec(p[2], Vec3(0, 10, 0) + expected * Vec3(0, 1, 0));
  }
  // Z=90 then X=90 moves the tip to +Z; X then Z moves it to -X: the order matters.
  const std::vector<Vec3> zx = test::JointPositions(
      ParseBvh(ChainWith("3 Zrotation Xrotation Yrotation", "90 90 0")).motion);
  ExpectVec(zx[2], Vec3(0, 10, 1));
  const std::vector<Vec3> xz = test::JointPositions(
      ParseBvh(ChainWith("3 Xrotation Zrotation Yrotation", "90 90 0")).motion);
  ExpectVec(xz[2], Vec3(-1, 10, 0));
}

TEST(Bvh, SixChannelChildAndPartialChannels) {
  // Position channels of a child replace its OFFSET.
  BvhFile f = ParseBvh(
      ChainWith("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "1 2 3 90 0 0"));
  ExpectVec(f.motion.translations[1], Vec3(1, 2, 3));
  std::vector<Vec3> p = test::JointPositions(f.motion);
  ExpectVec(p[1], Vec3(1, 2, 3));
  ExpectVec(p[2], Vec3(0, 2, 3));  // Rz(90) (0,1,0) = (-1,0,0)
  // Channels in any order, positions after rotations.
  f = ParseBvh(
      ChainWith("6 Yrotation Zposition Xrotation Yposition Zrotation Xposition", "90 3 0 2 0 1"));
  ExpectVec(f.motion.translations[1], Vec3(1, 2, 3));
  EXPECT_TRUE(f.motion.rotations[1].isApprox(Rot('Y', 90), 1e-12));
  // Only one position channel: the others come from OFFSET.
  f = ParseBvh(ChainWith("1 Yposition", "7"));
  ExpectVec(f.motion.translations[1], Vec3(0, 7, 0));
  EXPECT_TRUE(f.motion.rotations[1].isIdentity(0));
  // Two rotation channels.
  f = ParseBvh(ChainWith("2 Yrotation Xrotation", "30 40"));
  EXPECT_TRUE(f.motion.rotations[1].isApprox(Rot('Y', 30) * Rot('X', 40), 1e-12));
  // No channels on the child: it is fixed.
  f = ParseBvh(ChainWith("0", ""));
  ExpectVec(f.motion.translations[1], Vec3(0, 10, 0));
  EXPECT_EQ(f.num_channels(), 3);
  // Channel names in any letter case.
  f = ParseBvh(ChainWith("3 ZROTATION xrotation yRotation", "90 0 0"));
  EXPECT_TRUE(f.motion.rotations[1].isApprox(Rot('Z', 90), 1e-12));
}

TEST(Bvh, FpsOverrideAndScale) {
  std::string text = kChain;
  text.replace(text.find("0.04"), 4, "0.00833333");
  BvhFile f = ParseBvh(text);
  EXPECT_NEAR(f.motion.fps, 120.0, 1e-3);
  BvhReadOptions o;
  o.fps_override = 60;
  o.scale = 0.01;
  f = ParseBvh(text, "salsa", o);
  EXPECT_DOUBLE_EQ(f.motion.fps, 60.0);
  EXPECT_DOUBLE_EQ(f.header_frame_time, 0.00833333);
  ExpectVec(f.motion.skeleton.offsets[0], Vec3(0.01, 0.02, 0.03), 1e-15);
  ExpectVec(f.joints[1].end_site, Vec3(0, 0.05, 0), 1e-15);
  const std::vector<Vec3> p = test::JointPositions(f.motion);
  ExpectVec(p[2], Vec3(0.1, 0.2, 0.3), 1e-12);
  ExpectVec(p[3], Vec3(0.0, 0.2, 0.3), 1e-12);
  // A zero Frame Time is fine when the rate is overridden.
  text.replace(text.find("0.00833333"), 10, "0");
  EXPECT_THROW(ParseBvh(text), Error);
  EXPECT_DOUBLE_EQ(ParseBvh(text, "x", o).motion.fps, 60.0);
}

TEST(Bvh, TolerantOfLayoutVariants) {
  // CRLF line ends, braces on the JOINT line, "Frames:" split or joined, ".5" numbers, a BOM,
  // blank lines between frames, names with spaces.
  const std::string text =
      "\xEF\xBB\xBFHIERARCHY\r\nROOT my root {\r\n OFFSET +0 .5 -0.0\r\n CHANNELS 3 Zrotation "
      "Xrotation Yrotation\r\n End Site {\r\n  OFFSET 1 0 0 }\r\n}\r\nMOTION\r\nFrames:2\r\nFrame "
      "Time : .0083333\r\n90 0 0\r\n\r\n0 1e1 0\r\n\r\n";
  const BvhFile f = ParseBvh(text);
  EXPECT_EQ(f.motion.skeleton.names[0], "my root");
  ExpectVec(f.motion.skeleton.offsets[0], Vec3(0, 0.5, 0));
  EXPECT_EQ(f.motion.num_frames, 2u);
  EXPECT_NEAR(f.header_frame_time, 0.0083333, 1e-15);
  EXPECT_TRUE(f.motion.rotations[1].isApprox(Rot('X', 10), 1e-12));
  EXPECT_TRUE(f.joints[0].has_end_site);
}

// The fast decimal path must give exactly what strtod gives, also for long and odd numbers.
TEST(Bvh, NumbersMatchStrtod) {
  std::mt19937_64 rng(5);
  std::vector<std::string> numbers = {"0",
                                      "-0",
                                      "0.1",
                                      "-0.000001",
                                      "1234567.89012345",
                                      "-9999999.000000000001",
                                      "0.1234567890123456789",
                                      "1e-05",
                                      "-1.5E+3",
                                      "5.",
                                      ".25",
                                      "-.25",
                                      "+7",
                                      "0.00833333",
                                      "3.14159265358979323846",
                                      "1e7"};
  for (int i = 0; i < 3000; ++i) {
    const int int_digits = static_cast<int>(rng() % 6), dec_digits = static_cast<int>(rng() % 20);
    std::string n = (rng() % 2) ? "-" : "";
    for (int d = 0; d < int_digits; ++d) n += static_cast<char>('0' + rng() % 10);
    if (int_digits == 0) n += '0';
    n += '.';
    for (int d = 0; d < dec_digits; ++d) n += static_cast<char>('0' + rng() % 10);
    numbers.push_back(n);
  }
  std::string text =
      "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: " +
      std::to_string(numbers.size()) + "\nFrame Time: 1\n";
  for (const std::string& n : numbers) text += n + "\n";
  const BvhFile f = ParseBvh(text);
  ASSERT_EQ(f.motion.num_frames, numbers.size());
  for (std::size_t i = 0; i < numbers.size(); ++i)
    ASSERT_EQ(f.motion.translations[i].x(), std::strtod(numbers[i].c_str(), nullptr)) << numbers[i];
}

// Found by the fuzzer: 1e308 degrees made a NaN rotation the writer refused.
TEST(Bvh, HugeValuesStayFinite) {
  const BvhFile f = ParseBvh(ChainWith("3 Zrotation Xrotation Yrotation", "1e308 -1e300 720"));
  EXPECT_TRUE(f.motion.rotations[1].allFinite());
  // 720 degrees is the identity; 1e308 mod 360 is some exact angle.
  const Mat3 z = Rot('Z', std::fmod(1e308, 360.0)) * Rot('X', std::fmod(-1e300, 360.0));
  EXPECT_TRUE(f.motion.rotations[1].isApprox(z, 1e-9));
  EXPECT_NO_THROW(ParseBvh(FormatBvh(f)));
  BvhReadOptions big;
  big.scale = 1e10;
  EXPECT_THROW(ParseBvh(ChainWith("1 Xposition", "1e300"), "x", big), Error);
}

TEST(Bvh, ZeroFrames) {
  std::string text = kChain;
  text = text.substr(0, text.find("Frames:")) + "Frames: 0\nFrame Time: 0.1\n";
  const BvhFile f = ParseBvh(text);
  EXPECT_EQ(f.motion.num_frames, 0u);
  EXPECT_TRUE(f.motion.rotations.empty());
  const BvhFile g = ParseBvh(FormatBvh(f));
  EXPECT_EQ(g.motion.num_frames, 0u);
  EXPECT_EQ(g.motion.num_joints(), 2);
}

// Malformed input: an ap::Error whose message names the source and the line.
struct BadCase {
  const char* name;
  std::string text;
  int line;
  const char* says;
};

std::string Cut(const std::string& s, const std::string& at) { return s.substr(0, s.find(at)); }
std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const std::size_t k = s.find(from);
  EXPECT_NE(k, std::string::npos) << from;
  return s.replace(k, from.size(), to);
}

TEST(Bvh, MalformedInputGivesLineNumbers) {
  const std::string c = kChain;
  const std::vector<BadCase> cases = {
      {"empty", "", 1, "expected HIERARCHY"},
      {"not bvh", "hello world\n", 1, "expected 'HIERARCHY'"},
      {"truncated hierarchy", Cut(c, "End Site"), 10, "end of file"},
      {"truncated in offset", Cut(c, "10 0\n"), 8, "end of file"},
      {"truncated frames", Cut(c, "1 2 3 0 0 0 90"), 21, "only 2 frame lines"},
      {"truncated frame", Cut(c, "90 90 0\n"), 21, "has 6 values, expected 9"},
      {"bad number in offset", Replace(c, "OFFSET 0 10 0", "OFFSET 0 1x0 0"), 8, "bad number"},
      {"bad number in frame", Replace(c, "10 20 30", "10 2O 30"), 20, "bad number '2O'"},
      {"nan in frame", Replace(c, "10 20 30", "10 nan 30"), 20, "bad number 'nan'"},
      {"too few values", Replace(c, "10 20 30 90", "10 20 30"), 20, "has 8 values, expected 9"},
      {"too many values", Replace(c, "10 20 30 90", "10 20 30 90 1"), 20,
       "has 10 values, expected 9"},
      {"unknown channel",
       Replace(c, "Zrotation Xrotation Yrotation\n\t\tEnd",
               "Zrotation Xrotation Wrotation\n\t\tEnd"),
       9, "unknown channel 'Wrotation'"},
      {"channel twice",
       Replace(c, "Zrotation Xrotation Yrotation\n\t\tEnd",
               "Zrotation Xrotation Zrotation\n\t\tEnd"),
       9, "listed twice"},
      {"too many channels", Replace(c, "CHANNELS 3", "CHANNELS 7"), 9, "at most 6"},
      {"bad channel count", Replace(c, "CHANNELS 3", "CHANNELS -3"), 9, "bad channel count"},
      {"missing open brace", Replace(c, "\tJOINT child\n\t{", "\tJOINT child\n"), 8,
       "expected '{' after JOINT child"},
      {"missing close brace", Replace(c, "\t}\n}\nMOTION", "\t}\nMOTION"), 15, "missing '}'"},
      {"missing end site brace", Replace(c, "OFFSET 0 5 0\n\t\t}", "OFFSET 0 5 0\n"), 16,
       "missing '}'"},
      {"junk in end site", Replace(c, "OFFSET 0 5 0", "OFFSET 0 5 0 0"), 12,
       "expected '}' to close the End Site of child, got '0'"},
      {"extra close brace", Replace(c, "}\nMOTION", "}\n}\nMOTION"), 16, "unbalanced '}'"},
      {"no offset", Replace(c, "\t\tOFFSET 0 10 0\n", ""), 9, "has no OFFSET"},
      {"no channels", Replace(c, "\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n", ""), 9,
       "has no CHANNELS"},
      {"frame count mismatch", Replace(c, "Frames: 3", "Frames: 2"), 21, "more frame lines"},
      {"frames too many", Replace(c, "Frames: 3", "Frames: 4000000000000"), 17, "truncated"},
      {"bad frame count", Replace(c, "Frames: 3", "Frames: -3"), 17, "bad frame count"},
      {"missing frames", Replace(c, "Frames: 3", "Framez: 3"), 17, "expected 'Frames:'"},
      {"bad frame time", Replace(c, "0.04", "abc"), 18, "bad Frame Time"},
      {"zero frame time", Replace(c, "0.04", "0"), 18, "Frame Time must be positive"},
      {"junk after frame time", Replace(c, "0.04", "0.04 7"), 18, "after the Frame Time"},
      {"second root", Replace(c, "}\nMOTION", "}\nROOT b\n{\n}\nMOTION"), 16, "second ROOT"},
      {"joint without name", Replace(c, "JOINT child", "JOINT"), 6, "JOINT without a name"},
      {"brace in name", Replace(c, "JOINT child", "JOINT } child"), 6,
       "unexpected '}' in the name"},
      {"no motion", Cut(c, "MOTION"), 16, "expected MOTION"},
      {"garbage in joint", Replace(c, "\t\tOFFSET 0 10 0", "\t\tOFFSET 0 10 0 0"), 8,
       "unexpected '0'"},
  };
  for (const BadCase& bc : cases) {
    try {
      ParseBvh(bc.text, "in.bvh");
      ADD_FAILURE() << bc.name << ": no error";
    } catch (const Error& e) {
      const std::string msg = e.what();
      const std::string where = "in.bvh:" + std::to_string(bc.line) + ": ";
      EXPECT_EQ(msg.rfind(where, 0), 0u) << bc.name << ": " << msg;
      EXPECT_NE(msg.find(bc.says), std::string::npos) << bc.name << ": " << msg;
    }
  }
}

// The limits of bvh.h, each with a clear error before the memory it would take is allocated
// (10,000 joints without channels in 403 KB once took 1.9 GB; a Frame Time of 1e300 hung run).
TEST(Bvh, LimitsAreCheckedBeforeAllocating) {
  const auto says = [](const std::string& text, const std::string& what) {
    try {
      ParseBvh(text, "lim.bvh");
      ADD_FAILURE() << what << ": no error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  const std::string c = kChain;
  const auto frame_time = [&](const std::string& ft) {
    const std::size_t a = c.find("Frame Time:"), b = c.find('\n', a);
    return c.substr(0, a) + "Frame Time: " + ft + c.substr(b);
  };
  says(frame_time("1e+300"), "outside [1e-05, 60] s");
  says(frame_time("1e-7"), "outside [1e-05, 60] s");
  EXPECT_NO_THROW(ParseBvh(frame_time("0.0083333")));
  // Many joints, deep nesting, many joints without channels.
  const auto flat = [](int joints, std::size_t frames) {
    std::string t = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n";
    for (int j = 0; j < joints; ++j)
      t += "JOINT j" + std::to_string(j) + "\n{\nOFFSET 0 1 0\nCHANNELS 0\n}\n";
    t += "}\nMOTION\nFrames: " + std::to_string(frames) + "\nFrame Time: 0.1\n";
    for (std::size_t f = 0; f < frames; ++f) t += "0\n";
    return t;
  };
  says(flat(kBvhMaxJoints, 1), "more than 1024 joints");
  EXPECT_NO_THROW(ParseBvh(flat(kBvhMaxJoints - 1, 1)));
  says(flat(1000, 20000), "far more memory");
  std::string deep = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n";
  for (int j = 0; j < 300; ++j)
    deep += "JOINT j" + std::to_string(j) + "\n{\nOFFSET 0 1 0\nCHANNELS 0\n";
  says(deep, "nested more than 256 deep");
  // Coordinates beyond kilometres in any unit.
  says(ChainWith("1 Xposition", "1e308"), "beyond the limit of 1e7 units");
  says(Replace(c, "OFFSET 0 10 0", "OFFSET 0 1e200 0"), "beyond the limit of 1e7 units");
  BvhReadOptions fast;
  fast.fps_override = 1e300;
  EXPECT_THROW(ParseBvh(c, "x", fast), Error);
}

TEST(Bvh, MissingFileNamesThePath) {
  try {
    ReadBvh("/nonexistent/dir/x.bvh");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/x.bvh"), std::string::npos);
  }
  EXPECT_THROW(ReadBvh("/tmp"), Error);
}

class BvhFiles : public ::testing::Test {
 protected:
  std::string Path(const std::string& name) const { return tmp_ / name; }
  const test::TempDir tmp_{"ap_test_bvh"};
  const fs::path dir_ = tmp_.path();
};

TEST_F(BvhFiles, RoundTripOfParsedFile) {
  const BvhFile a = ParseBvh(kChain);
  WriteBvh(Path("a.bvh"), a);
  const BvhFile b = ReadBvh(Path("a.bvh"));
  EXPECT_LT(RelativeFkError(a.motion, b.motion), 1e-6);
  EXPECT_EQ(b.motion.skeleton.names, a.motion.skeleton.names);
  ASSERT_EQ(b.joints.size(), a.joints.size());
  for (std::size_t j = 0; j < a.joints.size(); ++j) {
    EXPECT_EQ(b.joints[j].channels, a.joints[j].channels);
    EXPECT_EQ(b.joints[j].has_end_site, a.joints[j].has_end_site);
    ExpectVec(b.joints[j].end_site, a.joints[j].end_site);
    ExpectVec(b.motion.skeleton.offsets[j], a.motion.skeleton.offsets[j]);
  }
  EXPECT_NEAR(b.motion.fps, 25.0, 1e-9);
  // Writing again gives the same text.
  EXPECT_EQ(FormatBvh(b), ap::test::Slurp(Path("a.bvh")));
  // The text is compact: no trailing zeros.
  EXPECT_NE(ap::test::Slurp(Path("a.bvh")).find("\n10 20 30 90 0 0 0 0 0\n"), std::string::npos);
}

// A random SMPL-22 motion with animated root translation.
Motion RandomSmplMotion(std::size_t frames, unsigned seed) {
  Motion m;
  m.skeleton = Smpl22();
  m.fps = 60;
  m.num_frames = frames;
  const std::size_t J = m.skeleton.names.size();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (std::size_t f = 0; f < frames; ++f) {
    for (std::size_t j = 0; j < J; ++j) {
      m.rotations.push_back(AxisAngleToMatrix(Vec3(2 * u(rng), 2 * u(rng), 2 * u(rng))));
      m.translations.push_back(j == 0 ? Vec3(u(rng), 1 + u(rng), u(rng)) : m.skeleton.offsets[j]);
    }
  }
  return m;
}

TEST_F(BvhFiles, RoundTripOfPlainMotion) {
  const Motion m = RandomSmplMotion(20, 7);
  BvhWriteOptions exact;
  exact.precision = 17;
  WriteBvh(Path("exact.bvh"), m, exact);
  const BvhFile b = ReadBvh(Path("exact.bvh"));
  EXPECT_LT(RelativeFkError(m, b.motion), 1e-9);
  EXPECT_DOUBLE_EQ(b.motion.fps, 60.0);
  // Depth-first order: SMPL-22 is not, so the joints come back reordered (same names).
  EXPECT_EQ(b.motion.skeleton.names[1], "left_hip");
  EXPECT_EQ(b.motion.skeleton.names[2], "left_knee");
  // Default layout: 6 channels on the root in ZXY, 3 elsewhere, End Sites on the leaves.
  EXPECT_EQ(b.joints[0].channels,
            (std::vector<BvhChannel>{BvhChannel::kXposition, BvhChannel::kYposition,
                                     BvhChannel::kZposition, BvhChannel::kZrotation,
                                     BvhChannel::kXrotation, BvhChannel::kYrotation}));
  for (std::size_t j = 1; j < b.joints.size(); ++j) EXPECT_EQ(b.joints[j].channels.size(), 3u);
  const int head = b.motion.skeleton.Find("head");
  EXPECT_TRUE(b.joints[head].has_end_site);
  EXPECT_FALSE(b.joints[0].has_end_site);

  // %.6g text: 1e-6 relative is too tight for random angles, 1e-4 is not.
  WriteBvh(Path("compact.bvh"), m);
  const double compact_err = RelativeFkError(m, ReadBvhMotion(Path("compact.bvh")));
  EXPECT_LT(compact_err, 1e-4);
  EXPECT_GT(compact_err, 0);

  // Another rotation order and frame time.
  BvhWriteOptions xyz = exact;
  EXPECT_TRUE(EulerOrder::Parse("XYZ", &xyz.order));
  xyz.frame_time = 0.5;
  WriteBvh(Path("xyz.bvh"), m, xyz);
  const BvhFile c = ReadBvh(Path("xyz.bvh"));
  EXPECT_EQ(c.joints[3].channels[0], BvhChannel::kXrotation);
  EXPECT_EQ(c.joints[3].channels[2], BvhChannel::kZrotation);
  EXPECT_DOUBLE_EQ(c.motion.fps, 2.0);
  EXPECT_LT(RelativeFkError(m, c.motion), 1e-9);

  // Scale out (metres to centimetres) and back in.
  BvhWriteOptions cm = exact;
  cm.scale = 100;
  WriteBvh(Path("cm.bvh"), m, cm);
  BvhReadOptions to_m;
  to_m.scale = 0.01;
  EXPECT_LT(RelativeFkError(m, ReadBvhMotion(Path("cm.bvh"), to_m)), 1e-9);
}

TEST_F(BvhFiles, AnimatedTranslationsGetPositionChannels) {
  Motion m = RandomSmplMotion(3, 9);
  m.translations[1 * smpl::kNumJoints + smpl::kLeftElbow] += Vec3(0.01, 0, 0);
  BvhWriteOptions o;
  o.precision = 17;
  const BvhFile b = ParseBvh(FormatBvh(m, o));
  const int elbow = b.motion.skeleton.Find("left_elbow");
  EXPECT_EQ(b.joints[elbow].channels.size(), 6u);
  EXPECT_EQ(b.joints[b.motion.skeleton.Find("left_wrist")].channels.size(), 3u);
  EXPECT_LT(RelativeFkError(m, b.motion), 1e-9);
  o.positions = BvhPositionChannels::kRootOnly;
  EXPECT_EQ(ParseBvh(FormatBvh(m, o)).joints[elbow].channels.size(), 3u);
  o.positions = BvhPositionChannels::kAll;
  EXPECT_EQ(ParseBvh(FormatBvh(m, o)).num_channels(), smpl::kNumJoints * 6);
}

TEST_F(BvhFiles, PartialChannelsRoundTrip) {
  const BvhFile a = ParseBvh(ChainWith("2 Yrotation Xrotation", "30 40"));
  const BvhFile b = ParseBvh(FormatBvh(a));
  EXPECT_EQ(b.joints[1].channels, a.joints[1].channels);
  EXPECT_TRUE(b.motion.rotations[1].isApprox(a.motion.rotations[1], 1e-12));
}

TEST_F(BvhFiles, BadMotionIsRefused) {
  Motion m = RandomSmplMotion(2, 1);
  m.rotations[5](0, 0) = std::nan("");
  EXPECT_THROW(FormatBvh(m), Error);
  m = RandomSmplMotion(2, 1);
  m.fps = 0;
  EXPECT_THROW(FormatBvh(m), Error);
  m = RandomSmplMotion(2, 1);
  m.rotations.pop_back();
  EXPECT_THROW(FormatBvh(m), Error);
}

TEST_F(BvhFiles, FailedWriteLeavesExistingFileIntact) {
  const std::string path = Path("keep.bvh");
  WriteBvh(path, ParseBvh(kChain));
  const std::string before = ap::test::Slurp(path);
  ASSERT_FALSE(before.empty());
  const Motion big = RandomSmplMotion(2000, 3);

  // 1. A bad motion: nothing is written.
  Motion bad = big;
  bad.translations[7].x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(WriteBvh(path, bad), Error);
  EXPECT_EQ(ap::test::Slurp(path), before);

  // 2. The write fails half way (file size limit: works even as root).
  struct rlimit old_limit {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old_limit), 0);
  auto old_handler = ::signal(SIGXFSZ, SIG_IGN);
  struct rlimit small = old_limit;
  small.rlim_cur = 4096;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  bool threw = false;
  std::string msg;
  try {
    WriteBvh(path, big);
  } catch (const Error& e) {
    threw = true;
    msg = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &old_limit);
  ::signal(SIGXFSZ, old_handler);
  EXPECT_TRUE(threw);
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_EQ(ap::test::Slurp(path), before);

  // 3. An unwritable directory (only meaningful when not root).
  if (::geteuid() != 0) {
    fs::permissions(dir_, fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_THROW(WriteBvh(path, big), Error);
    fs::permissions(dir_, fs::perms::owner_all);
    EXPECT_EQ(ap::test::Slurp(path), before);
  }

  // 4. A directory that does not exist.
  EXPECT_THROW(WriteBvh(Path("no/such/dir/x.bvh"), big), Error);

  // No temporary files are left behind.
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir_)) {
    ++entries;
    EXPECT_EQ(e.path().filename(), "keep.bvh");
  }
  EXPECT_EQ(entries, 1);
}

}  // namespace
}  // namespace ap
