// Raster charts: tick choice, bar heights in proportion to their values, lines in their
// colours, and clear errors on bad input.
#include <gtest/gtest.h>

#include "core/error.h"
#include "viz/plot.h"

namespace ap {
namespace {

TEST(Plot, NiceTicksUseStepsOfOneTwoOrFive) {
  EXPECT_EQ(NiceTicks(0, 9.3), (std::vector<double>{0, 2, 4, 6, 8, 10}));
  EXPECT_EQ(NiceTicks(0, 100), (std::vector<double>{0, 20, 40, 60, 80, 100}));
  const auto t = NiceTicks(0, 0.7);  // 0.7 / 5 = 0.14: step 0.2
  ASSERT_EQ(t.size(), 5u);
  EXPECT_NEAR(t[1], 0.2, 1e-12);
  EXPECT_NEAR(t.back(), 0.8, 1e-12);
  const auto u = NiceTicks(-3, 14);  // step 5, covering the range
  EXPECT_EQ(u.front(), -5);
  EXPECT_EQ(u.back(), 15);
  EXPECT_EQ(NiceTicks(0, 0).size(), 6u);              // a flat range still gets an axis
  EXPECT_EQ(NiceTicks(0, 1.8e-12), NiceTicks(0, 0));  // as does one of rounding alone
  EXPECT_THROW(NiceTicks(1, 0), Error);
}

// Pixel rows of `c` in column x.
int CountInColumn(const Image& img, int x, Rgb c) {
  int n = 0;
  for (int y = 0; y < img.height; ++y) n += img.At(x, y) == c;
  return n;
}

TEST(Plot, BarHeightsAreProportionalToValues) {
  const Rgb red{200, 0, 0}, blue{0, 0, 200};
  ChartOptions o;
  o.width = 600;
  o.height = 400;
  o.title = "TEST";
  o.y_label = "CM";
  const Image img = BarChart({"A", "B"}, {{"ONE", red, {2, 4}, {}}, {"TWO", blue, {1, 0}, {}}}, o);
  EXPECT_EQ(img.width, 600);
  EXPECT_EQ(img.height, 400);
  // The tallest red column in each half of the plot: B's bar is twice A's.
  int a = 0, b = 0;
  for (int x = 0; x < 300; ++x) a = std::max(a, CountInColumn(img, x, red));
  for (int x = 300; x < 600; ++x) b = std::max(b, CountInColumn(img, x, red));
  EXPECT_GT(a, 30);
  EXPECT_NEAR(static_cast<double>(b) / a, 2.0, 0.05);
  int blue_a = 0;
  for (int x = 0; x < 300; ++x) blue_a = std::max(blue_a, CountInColumn(img, x, blue));
  EXPECT_NEAR(static_cast<double>(blue_a) / a, 0.5, 0.05);
}

TEST(Plot, LinesAreDrawnInTheirColours) {
  const Rgb green{0, 160, 0};
  ChartOptions o;
  o.x_label = "TIME (S)";
  ChartSeries s{"MPJPE", green, {}, {}};
  for (int i = 0; i <= 100; ++i) {
    s.x.push_back(i / 60.0);
    s.y.push_back(5 + 3 * std::sin(i / 10.0));
  }
  const Image img = LineChart({s}, o);
  int green_columns = 0;
  for (int x = 0; x < img.width; ++x) green_columns += CountInColumn(img, x, green) > 0;
  EXPECT_GT(green_columns, img.width / 2);  // the line spans the plot
}

TEST(Plot, BadInputIsAnError) {
  ChartOptions o;
  EXPECT_THROW(BarChart({"A"}, {}, o), Error);
  EXPECT_THROW(BarChart({}, {{"S", {}, {}, {}}}, o), Error);
  EXPECT_THROW(BarChart({"A", "B"}, {{"S", {}, {1}, {}}}, o), Error);
  EXPECT_THROW(BarChart({"A"}, {{"S", {}, {NAN}, {}}}, o), Error);
  EXPECT_THROW(LineChart({{"S", {}, {1, 2}, {0}}}, o), Error);
  EXPECT_THROW(LineChart({{"S", {}, {}, {}}}, o), Error);
  o.width = 10;
  EXPECT_THROW(LineChart({{"S", {}, {1}, {0}}}, o), Error);
}

}  // namespace
}  // namespace ap
