// The output filter: its text form and errors, pass-through when off, a constant stays
// constant, jitter at rest is damped, a fast joint lags less with a larger beta, each body part
// filtered by its own setting, Reset.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"
#include "core/skeleton.h"
#include "runtime/smoothing.h"

namespace ap {
namespace {

TEST(Smoothing, ParsesItsTextFormAndSaysWhatIsWrong) {
  EXPECT_FALSE(ParseSmoothing("off").enabled());
  const SmoothingParams p = ParseSmoothing("8,1.5");
  for (const OneEuroParams& q : p.part) {
    EXPECT_DOUBLE_EQ(q.min_cutoff_hz, 8);
    EXPECT_DOUBLE_EQ(q.beta, 1.5);
    EXPECT_DOUBLE_EQ(q.d_cutoff_hz, 1);
  }
  EXPECT_DOUBLE_EQ(ParseSmoothing("8,1,2")[BodyPart::kLegs].d_cutoff_hz, 2);
  EXPECT_EQ(SmoothingToString(ParseSmoothing("20,1,1")), "20,1,1");
  EXPECT_EQ(SmoothingToString(SmoothingParams{}), "off");
  EXPECT_EQ(SmoothingToString(ParseSmoothing("trunk=off;legs=off;arms=off")), "off");
  EXPECT_EQ(SmoothingToString(ParseSmoothing("trunk=4,0,1;arms=4,0;legs=4,0,1")), "4,0,1");
  // A setting for the body, then parts of it set apart, in any order.
  const SmoothingParams parts = ParseSmoothing("24,0,1;legs=8,1;trunk=off");
  EXPECT_FALSE(parts[BodyPart::kTrunk].enabled());
  EXPECT_DOUBLE_EQ(parts[BodyPart::kLegs].min_cutoff_hz, 8);
  EXPECT_DOUBLE_EQ(parts[BodyPart::kLegs].beta, 1);
  EXPECT_DOUBLE_EQ(parts[BodyPart::kArms].min_cutoff_hz, 24);
  EXPECT_TRUE(parts.enabled());
  EXPECT_EQ(SmoothingToString(parts), "trunk=off;legs=8,1,1;arms=24,0,1");
  EXPECT_EQ(ParseSmoothing(SmoothingToString(parts)), parts);
  EXPECT_EQ((OneEuroParams{0, 3, 2}), OneEuroParams{});  // off is off, whatever else it says
  EXPECT_FALSE((OneEuroParams{8, 0, 1}) == (OneEuroParams{8, 0, 2}));
  EXPECT_TRUE(ParseSmoothing("arms=6,0").enabled());
  EXPECT_FALSE(ParseSmoothing("arms=6,0")[BodyPart::kTrunk].enabled());
  const std::pair<const char*, const char*> bad[] = {{"abc", "'abc' is not a number"},
                                                     {"8", "'8' is not a setting"},
                                                     {"8,1,2,3", "is not a setting"},
                                                     {"8,x", "'x' is not a number"},
                                                     {"-1,0", "min cutoff"},
                                                     {"8,-1", "beta"},
                                                     {"8,1,0", "derivative cutoff"},
                                                     {"nan,1", "min cutoff"},
                                                     {"8,1 ", "'1 ' is not a number"},
                                                     {"", "empty"},
                                                     {"neck=8,0", "'neck' is not a body part"},
                                                     {"legs=8,0;legs=4,0", "legs is set twice"},
                                                     {"legs=8,0;4,0", "'4,0' names no part"},
                                                     {"arms=-2,0", "min cutoff"},
                                                     {"arms=", "'' is not a setting"}};
  for (const auto& [text, why] : bad) {
    try {
      ParseSmoothing(text);
      ADD_FAILURE() << "no error for '" << text << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  }
}

TEST(Smoothing, BodyPartsCoverTheSkeletonAsNamed) {
  int count[kBodyParts] = {};
  for (int j = 0; j < smpl::kNumJoints; ++j) ++count[static_cast<int>(BodyPartOfJoint(j))];
  EXPECT_EQ(count[0], 6);  // pelvis, spine1-3, neck, head
  EXPECT_EQ(count[1], 8);  // hips, knees, ankles, feet
  EXPECT_EQ(count[2], 8);  // collars, shoulders, elbows, wrists
  EXPECT_EQ(BodyPartOfJoint(15), BodyPart::kTrunk);
  EXPECT_EQ(BodyPartOfJoint(10), BodyPart::kLegs);
  EXPECT_EQ(BodyPartOfJoint(13), BodyPart::kArms);
}

// Each group is filtered by its part's setting: with only the legs filtered, a jump passes
// through every trunk and arm value (and the pelvis offset), and is damped in every leg value.
TEST(Smoothing, EachBodyPartHasItsOwnSetting) {
  OutputSmoother s(ParseSmoothing("legs=2,0,1"), 135);
  std::vector<float> x(135, 0.f);
  s.Filter(x.data(), 1 / 60.0);
  std::vector<float> y(135, 1.f);
  s.Filter(y.data(), 1 / 60.0);
  for (int i = 0; i < 135; ++i) {
    const bool leg = i < 132 && BodyPartOfJoint(i / 6) == BodyPart::kLegs;
    if (leg)
      EXPECT_LT(y[i], 0.5f) << i;
    else
      EXPECT_EQ(y[i], 1.f) << i;
  }
}

TEST(Smoothing, OffPassesThroughAndAConstantStaysConstant) {
  std::vector<float> x(132);
  for (int i = 0; i < 132; ++i) x[i] = 0.01f * static_cast<float>(i);
  OutputSmoother off(SmoothingParams{}, 132), on(SmoothingParams::All({2, 1, 1}), 132);
  for (int f = 0; f < 10; ++f) {
    std::vector<float> a = x, b = x;
    if (f % 2) a[7] += 0.5f;  // off: even a jump passes through
    std::vector<float> a_in = a;
    off.Filter(a.data(), 1 / 60.0);
    on.Filter(b.data(), 1 / 60.0);
    EXPECT_EQ(a, a_in);
    EXPECT_EQ(b, x);
  }
  EXPECT_THROW(OutputSmoother(SmoothingParams::All({2, 0, 1}), 100), Error);
  EXPECT_THROW(OutputSmoother(SmoothingParams::All({2, -1, 1}), 132), Error);
}

// Frame-to-frame change of one value over a noisy constant, filtered or not.
double Roughness(const OneEuroParams& p) {
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.f, 0.02f);
  OutputSmoother s(SmoothingParams::All(p), 135);
  double prev = 0, sum = 0;
  for (int f = 0; f < 600; ++f) {
    std::vector<float> x(135, 0.5f);
    for (float& v : x) v += noise(rng);
    s.Filter(x.data(), 1 / 60.0);
    if (f > 0) sum += std::abs(x[40] - prev);
    prev = x[40];
  }
  return sum / 599;
}

TEST(Smoothing, DampsJitterAtRest) {
  const double raw = Roughness({}), filtered = Roughness({2, 0, 1});
  EXPECT_LT(filtered, 0.25 * raw) << raw << " " << filtered;
}

// Lag of a value moving at `speed` units per second, after a second of it.
double RampLag(double beta, int index) {
  OutputSmoother s(SmoothingParams::All({1, beta, 1}), 135);
  double lag = 0;
  for (int f = 0; f <= 60; ++f) {
    std::vector<float> x(135, 0.f);
    x[index] = static_cast<float>(2.0 * f / 60);
    s.Filter(x.data(), 1 / 60.0);
    lag = 2.0 * f / 60 - x[index];
  }
  return lag;
}

TEST(Smoothing, AFastValueLagsLessWithALargerBeta) {
  for (int index : {10, 133}) {  // a joint's 6D value, the pelvis offset
    const double slow = RampLag(0, index), fast = RampLag(10, index);
    EXPECT_GT(slow, 0.1) << index;
    EXPECT_LT(fast, 0.25 * slow) << index;
  }
}

TEST(Smoothing, ResetPassesTheNextFrameThrough) {
  OutputSmoother s(SmoothingParams::All({1, 0, 1}), 132);
  std::vector<float> x(132, 0.f);
  s.Filter(x.data(), 1 / 60.0);
  std::vector<float> y(132, 1.f);
  s.Filter(y.data(), 1 / 60.0);
  EXPECT_LT(y[0], 0.5f);
  s.Reset();
  std::vector<float> z(132, 1.f);
  s.Filter(z.data(), 1 / 60.0);
  EXPECT_EQ(z[0], 1.f);
}

}  // namespace
}  // namespace ap
