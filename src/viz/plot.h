// Raster charts for reports (docs/results.md): grouped bar charts and line charts with axes,
// "nice" ticks, grid lines, a legend and labels in the 5x7 font of viz/render.h, as Images for
// WritePng. The value axis starts at zero (errors) unless the data goes below it.
#pragma once

#include <string>
#include <vector>

#include "viz/render.h"

namespace ap {

struct ChartSeries {
  std::string label;  // legend entry
  Rgb color;
  std::vector<double> y;  // bar charts: one per category; line charts: one per x
  std::vector<double> x;  // line charts only
};

struct ChartOptions {
  int width = 1200, height = 480;  // pixels
  std::string title, x_label, y_label;
  int text_scale = 2;  // font pixels per glyph pixel
  Rgb background{255, 255, 255};
};

// Bars of every series side by side in each category (labels under the groups). Throws
// ap::Error on no series or categories, a series of the wrong length, non-finite values, or a
// size out of 200..8000 pixels.
Image BarChart(const std::vector<std::string>& categories, const std::vector<ChartSeries>& series,
               const ChartOptions& options);
// A polyline per series over a shared x axis. Throws ap::Error as BarChart, and when a series'
// x and y differ in length or it has no points.
Image LineChart(const std::vector<ChartSeries>& series, const ChartOptions& options);

// Tick positions covering [lo, hi] at a step of 1, 2 or 5 times a power of ten, about `target`
// of them; the first is <= lo and the last >= hi. For the charts and their tests.
std::vector<double> NiceTicks(double lo, double hi, int target = 5);

}  // namespace ap
