// The output filter: its text form and errors, pass-through when off, a constant stays
// constant, jitter at rest is damped, a fast joint lags less with a larger beta, Reset.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"
#include "runtime/smoothing.h"

namespace ap {
namespace {

TEST(Smoothing, ParsesItsTextFormAndSaysWhatIsWrong) {
  EXPECT_FALSE(ParseSmoothing("off").enabled());
  const SmoothingParams p = ParseSmoothing("8,1.5");
  EXPECT_DOUBLE_EQ(p.min_cutoff_hz, 8);
  EXPECT_DOUBLE_EQ(p.beta, 1.5);
  EXPECT_DOUBLE_EQ(p.d_cutoff_hz, 1);
  EXPECT_DOUBLE_EQ(ParseSmoothing("8,1,2").d_cutoff_hz, 2);
  EXPECT_EQ(SmoothingToString(ParseSmoothing("20,1,1")), "20,1,1");
  EXPECT_EQ(SmoothingToString(SmoothingParams{}), "off");
  const std::pair<const char*, const char*> bad[] = {
      {"abc", "'abc' is not a number"}, {"8", "expected off or"}, {"8,1,2,3", "expected off or"},
      {"8,x", "'x' is not a number"},   {"-1,0", "min cutoff"},   {"8,-1", "beta"},
      {"8,1,0", "derivative cutoff"},   {"nan,1", "min cutoff"},  {"8,1 ", "'1 ' is not a number"},
      {"", "expected off or"}};
  for (const auto& [text, why] : bad) {
    try {
      ParseSmoothing(text);
      ADD_FAILURE() << "no error for '" << text << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  }
}

TEST(Smoothing, OffPassesThroughAndAConstantStaysConstant) {
  std::vector<float> x(132);
  for (int i = 0; i < 132; ++i) x[i] = 0.01f * static_cast<float>(i);
  OutputSmoother off(SmoothingParams{}, 132), on(SmoothingParams{2, 1, 1}, 132);
  for (int f = 0; f < 10; ++f) {
    std::vector<float> a = x, b = x;
    if (f % 2) a[7] += 0.5f;  // off: even a jump passes through
    std::vector<float> a_in = a;
    off.Filter(a.data(), 1 / 60.0);
    on.Filter(b.data(), 1 / 60.0);
    EXPECT_EQ(a, a_in);
    EXPECT_EQ(b, x);
  }
  EXPECT_THROW(OutputSmoother(SmoothingParams{2, 0, 1}, 100), Error);
  EXPECT_THROW(OutputSmoother(SmoothingParams{2, -1, 1}, 132), Error);
}

// Frame-to-frame change of one value over a noisy constant, filtered or not.
double Roughness(const SmoothingParams& p) {
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.f, 0.02f);
  OutputSmoother s(p, 135);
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
  OutputSmoother s(SmoothingParams{1, beta, 1}, 135);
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
  OutputSmoother s(SmoothingParams{1, 0, 1}, 132);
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
