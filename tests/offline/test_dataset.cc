// Prepared datasets: write/load round trip, clear errors on bad files, an intact old file after
// a failed write, and the window sampler (content, augmentation, resumable state).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "offline/dataset.h"
#include "runtime/features.h"

namespace ap {
namespace {

constexpr int kJoints = smpl::kNumJoints;

Motion Wave(std::size_t frames) {
  Motion m = test::RestMotion(frames);
  for (std::size_t f = 0; f < frames; ++f) {
    m.translations[f * kJoints] = Vec3(0.01 * static_cast<double>(f), 0.9, 0);
    m.rotations[f * kJoints + 16] = AxisRotation(2, 0.02 * static_cast<double>(f));
  }
  return m;
}

std::string WriteSmall(const std::string& name) {
  const std::string path = test::ScratchDir() / name;
  DatasetInfo info;
  info.description = "test";
  WriteDataset(path, info, {MakeSequence(Wave(50), "a", 3), MakeSequence(Wave(45), "b", 3)});
  return path;
}

TEST(Dataset, RoundTripKeepsEveryArray) {
  const std::string path = WriteSmall("rt.apds");
  const auto ds = Dataset::Load(path);
  ASSERT_EQ(ds->size(), 2u);
  EXPECT_EQ(ds->total_frames(), 95u);
  EXPECT_EQ(ds->feature_dim(), 54);
  EXPECT_EQ((*ds)[1].name, "b");
  const SequenceArrays want = MakeSequence(Wave(45), "b", 3);
  const SequenceView& v = (*ds)[1];
  for (std::size_t i = 0; i < want.features.size(); ++i) ASSERT_EQ(v.features[i], want.features[i]);
  for (std::size_t i = 0; i < want.head.size(); ++i) ASSERT_EQ(v.head[i], want.head[i]);
  // Ground truth is consistent: the root array is joint 0 of positions; head position is joint 15.
  EXPECT_FLOAT_EQ(v.root[3 * 10], v.positions[66 * 10]);
  EXPECT_FLOAT_EQ(v.head[12 * 10 + 9], v.positions[66 * 10 + 3 * 15]);
  // Shoulder rotation about z by 0.02 f, stored as axis-angle.
  EXPECT_NEAR(v.local_aa[66 * 10 + 3 * 16 + 2], 0.2, 1e-6);
}

TEST(Dataset, BadFilesGiveClearErrors) {
  const std::string path = WriteSmall("bad.apds");
  const std::string bytes = test::Slurp(path);
  auto write = [](const std::string& p, const std::string& b) {
    std::ofstream(p, std::ios::binary) << b;
  };
  const std::string trunc = test::ScratchDir() / "trunc.apds";
  write(trunc, bytes.substr(0, bytes.size() - 100));
  try {
    Dataset::Load(trunc);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  const std::string magic = test::ScratchDir() / "magic.apds";
  write(magic, "NOTADATASET" + bytes);
  EXPECT_THROW(Dataset::Load(magic), Error);
  EXPECT_THROW(Dataset::Load(test::ScratchDir() / "none.apds"), Error);
  // A header length of 1 GB in a 20-byte file (found by fuzz_apds: it was allocated first).
  std::string huge = bytes.substr(0, 8);
  const std::uint64_t gb = 1u << 30;
  huge.append(reinterpret_cast<const char*>(&gb), 8);
  huge += "{}  ";
  const std::string huge_path = test::ScratchDir() / "huge-header.apds";
  write(huge_path, huge);
  try {
    Dataset::Load(huge_path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated or corrupt dataset header"), std::string::npos)
        << e.what();
  }
}

// Headers that lie: each gets a clear error before anything is read or allocated from it, and
// never a read outside the data (an offset that wraps past 2^64 once crashed eval).
TEST(Dataset, LyingHeadersAreRefused) {
  const std::string path = WriteSmall("lying.apds");
  const std::string bytes = test::Slurp(path);
  std::uint64_t len = 0;
  std::memcpy(&len, bytes.data() + 8, 8);
  const nlohmann::json header = nlohmann::json::parse(bytes.substr(16, len));
  const auto expect_error = [&](const std::string& what, const std::string& message,
                                const auto& edit) {
    nlohmann::json h = header;
    edit(h);
    std::string text = h.dump();
    ASSERT_LE(text.size(), len) << what;
    text.resize(len, ' ');
    const std::string bad = test::ScratchDir() / "lying-edit.apds";
    std::ofstream(bad, std::ios::binary) << bytes.substr(0, 16) + text + bytes.substr(16 + len);
    try {
      Dataset::Load(bad);
      ADD_FAILURE() << what << ": loaded";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << what << ": " << e.what();
    }
  };
  using J = nlohmann::json;
  expect_error("wrapping offset", "lies outside", [](J& h) {
    h["sequences"][1]["offset"] = std::numeric_limits<std::uint64_t>::max() - 99'899'999;
    h["sequences"][1]["frames"] = 300000;
  });
  expect_error("offset past the end", "lies outside",
               [](J& h) { h["sequences"][1]["offset"] = h["total_floats"]; });
  expect_error("1e9 floats promised", "truncated", [](J& h) { h["total_floats"] = 1000000000; });
  expect_error("2^62 floats promised", "truncated",
               [](J& h) { h["total_floats"] = std::uint64_t{1} << 62; });
  expect_error("empty sequence", "no frames", [](J& h) { h["sequences"][0]["frames"] = 0; });
  expect_error("overlap", "overlaps",
               [](J& h) { h["sequences"][1]["offset"] = h["sequences"][0]["offset"]; });
  expect_error("fps", "fps", [](J& h) { h["fps"] = 1e300; });
  expect_error("feature_dim", "feature_dim 72 does not match 3 trackers",
               [](J& h) { h["feature_dim"] = 72; });
  expect_error("a float count", "'frames' must be a non-negative integer",
               [](J& h) { h["sequences"][0]["frames"] = 7.8e42; });
  expect_error("a negative count", "'total_floats' must be a non-negative integer",
               [](J& h) { h["total_floats"] = -5; });
  expect_error("trackers wrapping to 3", "num_trackers must be 3 or 4",
               [](J& h) { h["num_trackers"] = (std::int64_t{1} << 32) + 3; });
  // A non-finite value in the data (eval once printed inf and -nan with exit 0).
  std::string nan_bytes = bytes;
  const float inf = std::numeric_limits<float>::infinity();
  std::memcpy(&nan_bytes[16 + len + 4 * 100], &inf, 4);
  const std::string nan_path = test::ScratchDir() / "lying-nan.apds";
  std::ofstream(nan_path, std::ios::binary) << nan_bytes;
  try {
    Dataset::Load(nan_path);
    ADD_FAILURE() << "non-finite data loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("value 100 of the data is not finite"), std::string::npos)
        << e.what();
  }
}

TEST(Dataset, FailedWriteLeavesOldFileIntact) {
  const std::string path = WriteSmall("keep.apds");
  SequenceArrays broken = MakeSequence(Wave(10), "broken", 3);
  broken.targets.pop_back();  // inconsistent arrays
  EXPECT_THROW(WriteDataset(path, {}, {broken}), Error);
  EXPECT_EQ(Dataset::Load(path)->size(), 2u);
  EXPECT_THROW(WriteDataset("/nonexistent-dir/x.apds", {}, {broken}), Error);
}

// Window k of the stream is the same whoever draws it and whatever was drawn before: a batch
// drawn in two slices (as two data-parallel ranks draw it) is the batch drawn whole.
TEST(Sampler, WindowsComeFromTheDataAndDependOnlyOnTheirIndex) {
  const auto ds = Dataset::Load(WriteSmall("sampler.apds"));
  SamplerOptions o;
  o.augment = false;
  WindowSampler s(ds, {0, 1}, o);
  const int B = 8, T = 40;
  std::vector<float> x(B * T * 54), y(B * T * 132);
  s.Sample(0, B, T, x.data(), y.data());
  for (int b = 0; b < B; ++b) {
    // Find the window in one of the sequences by its first frame's root x (0.01 f).
    bool found = false;
    for (std::size_t i = 0; i < ds->size() && !found; ++i) {
      const SequenceView& v = (*ds)[i];
      for (std::size_t start = 0; start + T <= v.frames && !found; ++start)
        found = std::equal(x.begin() + b * T * 54, x.begin() + (b + 1) * T * 54,
                           v.features + start * 54) &&
                std::equal(y.begin() + b * T * 132, y.begin() + (b + 1) * T * 132,
                           v.targets + start * 132);
    }
    EXPECT_TRUE(found) << "window " << b;
  }
  std::vector<float> x1(x.size()), y1(y.size()), x2(x.size()), y2(y.size());
  WindowSampler other(ds, {0, 1}, o);
  other.Sample(1000, 3, T, x2.data(), y2.data());  // draws from elsewhere first
  other.Sample(B / 2, B - B / 2, T, x2.data() + (B / 2) * T * 54, y2.data() + (B / 2) * T * 132);
  other.Sample(0, B / 2, T, x2.data(), y2.data());
  EXPECT_EQ(x, x2);
  EXPECT_EQ(y, y2);
  s.Sample(B, B, T, x1.data(), y1.data());  // the next windows are others
  EXPECT_NE(x, x1);
  EXPECT_THROW(s.Sample(0, 1, 60, x.data(), y.data()), Error);  // no sequence has 60 frames
}

TEST(Sampler, AugmentationIsARigidYawAndShift) {
  const auto ds = Dataset::Load(WriteSmall("aug.apds"));
  SamplerOptions o;
  o.seed = 3;
  WindowSampler s(ds, {0}, o);  // sequence 0 has 50 frames: 11 possible windows
  const int T = 40;
  std::vector<float> x(T * 54), y(T * 132);
  s.Sample(0, 1, T, x.data(), y.data());
  // Rotation velocities are unchanged by a world yaw; the head's height too.
  const SequenceView& v = (*ds)[0];
  bool matched = false;
  for (std::size_t start = 0; start + T <= v.frames; ++start) {
    bool ok = true;
    for (int t = 0; t < T && ok; ++t)
      for (int k = 18; k < 36 && ok; ++k)
        ok = std::abs(x[t * 54 + k] - v.features[(start + t) * 54 + k]) < 1e-5f;
    for (int t = 0; t < T && ok; ++t)
      ok = std::abs(x[t * 54 + 37] - v.features[(start + t) * 54 + 37]) < 1e-5f;
    matched |= ok;
  }
  EXPECT_TRUE(matched);
  // The pelvis orientation's first column stays a unit vector.
  EXPECT_NEAR(std::hypot(y[0], y[1], y[2]), 1.0, 1e-5);
}

TEST(Sampler, TwistAugmentationTurnsOnlyTheLeafTrackers) {
  const auto ds = Dataset::Load(WriteSmall("twist.apds"));
  SamplerOptions plain, twisted;
  plain.seed = twisted.seed = 5;
  twisted.max_twist_deg = 60;
  WindowSampler a(ds, {0}, plain), b(ds, {0}, twisted);
  const int T = 40;
  std::vector<float> xa(T * 54), ya(T * 132), xb(T * 54), yb(T * 132);
  // The first window draws the same start, yaw and shift; then the twist draws follow.
  a.Sample(0, 1, T, xa.data(), ya.data());
  b.Sample(0, 1, T, xb.data(), yb.data());
  double turned = 0;
  for (int t = 0; t < T; ++t) {
    const float* p = &xa[t * 54];
    const float* q = &xb[t * 54];
    for (int k = 36; k < 54; ++k) EXPECT_NEAR(p[k], q[k], 1e-6) << "position feature " << k;
    for (int k = 0; k < 18; ++k) turned += std::abs(p[k] - q[k]);
    // The head turns by at most 60 deg.
    const auto head = [](const float* x) {
      Vec6 d;
      for (int k = 0; k < 6; ++k) d[k] = x[k];
      return SixDToMatrix(d);
    };
    const Mat3 r = head(p), s = head(q);
    EXPECT_LE(Eigen::AngleAxisd(r.transpose() * s).angle(), kPi / 3 + 1e-5);
    // Targets: only the head's and the wrists' local rotations change.
    for (int k = 0; k < 132; ++k) {
      const int joint = k / 6;
      if (joint != 15 && joint != 20 && joint != 21) {
        EXPECT_NEAR(ya[t * 132 + k], yb[t * 132 + k], 1e-6) << "target " << k;
      }
    }
  }
  EXPECT_GT(turned, 1e-2);
}

// data.mirror: each window is either the plain one or exactly its mirror image, and both occur.
TEST(Sampler, MirrorAugmentationMirrorsHalfTheWindows) {
  const auto ds = Dataset::Load(WriteSmall("mirror.apds"));
  const int T = 40;
  int mirrored = 0, plain_count = 0;
  for (std::uint64_t seed = 1; seed <= 16; ++seed) {
    SamplerOptions plain, mirror;
    plain.seed = mirror.seed = seed;
    mirror.mirror = true;
    WindowSampler a(ds, {0}, plain), b(ds, {0}, mirror);
    std::vector<float> xa(T * 54), ya(T * 132), xb(T * 54), yb(T * 132);
    a.Sample(0, 1, T, xa.data(), ya.data());  // the same start, yaw and shift are drawn first
    b.Sample(0, 1, T, xb.data(), yb.data());
    if (xa == xb && ya == yb) {
      ++plain_count;
      continue;
    }
    MirrorFeatures(xa.data(), T, 3);
    MirrorTargets(ya.data(), T);
    EXPECT_EQ(xa, xb) << "seed " << seed;
    EXPECT_EQ(ya, yb) << "seed " << seed;
    ++mirrored;
  }
  EXPECT_GT(mirrored, 2);
  EXPECT_GT(plain_count, 2);
}

// The ground truth's foot contacts: the left foot stands, the right one swings (the right hip
// turns back and forth), so the left foot's contacts are all 1 and the right one's mostly 0;
// mirrored windows swap them, and a faster playback makes the same swing count as faster.
Motion RightLegSwing(std::size_t frames) {
  Motion m = test::RestMotion(frames);
  for (std::size_t f = 0; f < frames; ++f)
    m.rotations[f * kJoints + smpl::kRightHip] =
        AxisRotation(0, 0.6 * std::sin(2 * kPi * 1.5 * static_cast<double>(f) / 60));
  return m;
}

TEST(Sampler, ContactsAreTheGroundTruthsStandingFeet) {
  const std::string path = test::ScratchDir() / "contacts.apds";
  DatasetInfo info;
  info.description = "test";
  WriteDataset(path, info, {MakeSequence(RightLegSwing(400), "swing", 3)});
  const auto ds = Dataset::Load(path);
  const int B = 16, T = 40;
  std::vector<float> x(B * T * 54), y(B * T * 132), c(B * T * 2, -1.f);
  const auto stands = [&](int side) {
    int n = 0;
    for (int k = 0; k < B * T; ++k) n += c[2 * k + side] == 1.f;
    return n;
  };
  SamplerOptions plain;
  plain.augment = false;
  WindowSampler s(ds, {0}, plain);
  s.Sample(0, B, T, x.data(), y.data(), c.data());
  for (float v : c) ASSERT_TRUE(v == 0.f || v == 1.f);
  EXPECT_EQ(stands(0), B * T);
  // The swing's peak foot speed is about 2.8 m/s; it is below 0.6 m/s only near its turns.
  EXPECT_GT(stands(1), 0);
  EXPECT_LT(stands(1), B * T / 4);
  // Without the contacts argument the windows are the same.
  std::vector<float> x2(x.size()), y2(y.size());
  s.Sample(0, B, T, x2.data(), y2.data());
  EXPECT_EQ(x, x2);
  EXPECT_EQ(y, y2);

  SamplerOptions fast = plain;
  fast.augment = true;
  fast.min_speed = fast.max_speed = 2;  // twice as fast: fewer frames slow enough to stand
  WindowSampler f(ds, {0}, fast);
  const int right_plain = stands(1);
  f.Sample(0, B, T, x.data(), y.data(), c.data());
  EXPECT_EQ(stands(0), B * T);
  EXPECT_LT(stands(1), right_plain);

  SamplerOptions mirrored = plain;
  mirrored.augment = true;
  mirrored.mirror = true;
  WindowSampler m(ds, {0}, mirrored);
  m.Sample(0, B, T, x.data(), y.data(), c.data());
  int left_stands = 0, right_stands = 0;  // windows whose left / right foot stands throughout
  for (int b = 0; b < B; ++b) {
    bool left = true, right = true;
    for (int t = 0; t < T; ++t) {
      left = left && c[(b * T + t) * 2] == 1.f;
      right = right && c[(b * T + t) * 2 + 1] == 1.f;
    }
    left_stands += left;
    right_stands += right;
  }
  EXPECT_EQ(left_stands + right_stands, B);
  EXPECT_GT(left_stands, 0);
  EXPECT_GT(right_stands, 0);
}

TEST(Sampler, TwistRateTurnsTheTrackersAcrossTheWindow) {
  const auto ds = Dataset::Load(WriteSmall("twist-rate.apds"));
  SamplerOptions plain, turning;
  plain.seed = turning.seed = 9;
  turning.max_twist_rate_dps = 120;  // no offset: the twist is 0 at the window's centre
  WindowSampler a(ds, {0}, plain), b(ds, {0}, turning);
  const int T = 40;
  std::vector<float> xa(T * 54), ya(T * 132), xb(T * 54), yb(T * 132);
  a.Sample(0, 1, T, xa.data(), ya.data());
  b.Sample(0, 1, T, xb.data(), yb.data());
  const auto six = [](const float* x) {
    Vec6 d;
    for (int k = 0; k < 6; ++k) d[k] = x[k];
    return SixDToMatrix(d);
  };
  std::vector<double> head_angle(T);
  for (int t = 0; t < T; ++t) {
    for (int k = 36; k < 54; ++k) EXPECT_NEAR(xa[t * 54 + k], xb[t * 54 + k], 1e-6) << k;
    head_angle[t] = Eigen::AngleAxisd(six(&xa[t * 54]).transpose() * six(&xb[t * 54])).angle();
    // At most 120 deg/s * (T - 1) / 2 frames / 60 fps from the centre.
    EXPECT_LE(head_angle[t], kPi / 180 * 120 * std::abs(t - 19.5) / 60 + 1e-5) << t;
  }
  EXPECT_GT(head_angle[0], 1e-3);  // the ends are turned, in opposite directions
  const Mat3 first = six(&xa[0]).transpose() * six(&xb[0]);
  const Mat3 last = six(&xa[(T - 1) * 54]).transpose() * six(&xb[(T - 1) * 54]);
  EXPECT_NEAR(Eigen::AngleAxisd(first * last).angle(), 0, 1e-4);
}

TEST(SplitSequences, ATakesSideFollowsItsNameNotTheFilesOrder) {
  std::vector<std::string> names;
  for (int i = 0; i < 400; ++i) names.push_back("dataset-1/take_" + std::to_string(i) + ".bvh");
  auto val_names = [](const std::vector<std::string>& n, std::uint64_t seed) {
    std::vector<std::size_t> train, val;
    SplitSequences(n, 0.05, seed, &train, &val);
    EXPECT_EQ(train.size() + val.size(), n.size());
    std::vector<std::string> out;
    for (std::size_t i : val) out.push_back(n[i]);
    std::sort(out.begin(), out.end());
    return out;
  };
  const auto val = val_names(names, 0);
  EXPECT_EQ(val.size(), 20u);  // round(5% of 400)
  std::vector<std::string> reversed(names.rbegin(), names.rend());
  EXPECT_EQ(val_names(reversed, 0), val);  // the same takes, in another order
  EXPECT_NE(val_names(names, 1), val);     // another seed, another split
  // Indices sorted, every index once.
  std::vector<std::size_t> train, v;
  SplitSequences(names, 0.05, 0, &train, &v);
  EXPECT_TRUE(std::is_sorted(train.begin(), train.end()));
  EXPECT_TRUE(std::is_sorted(v.begin(), v.end()));
  SplitSequences({}, 0.05, 0, &train, &v);
  EXPECT_TRUE(train.empty() && v.empty());
}

}  // namespace
}  // namespace ap
