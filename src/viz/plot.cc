// Raster charts; see plot.h.
#include "viz/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"

namespace ap {

std::vector<double> NiceTicks(double lo, double hi, int target) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || hi < lo) throw Error("chart: bad axis range");
  // A range that only rounding makes (an exact IK's 1e-12 cm) gets the axis of a flat one.
  const double scale = std::max(std::abs(lo), std::abs(hi));
  if (hi - lo < 1e-6 * std::max(1.0, scale)) hi = lo + (scale < 1e-6 ? 1.0 : std::abs(lo) * 0.1);
  const double raw = (hi - lo) / std::max(1, target);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10 * p;
  for (double m : {1.0, 2.0, 5.0})
    if (m * p >= raw * 0.999) {
      step = m * p;
      break;
    }
  std::vector<double> ticks;
  const double first = std::floor(lo / step + 1e-9) * step;
  for (double t = first;; t += step) {
    ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
    if (t >= hi - step * 1e-9) break;
  }
  return ticks;
}

namespace {

const Rgb kInk{30, 30, 30}, kGrid{225, 225, 228}, kAxis{90, 90, 90};

std::string TickLabel(double v, double step) {
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

void CheckCommon(const std::vector<ChartSeries>& series, const ChartOptions& o) {
  if (o.width < 200 || o.height < 200 || o.width > 8000 || o.height > 8000)
    throw Error("chart: size " + std::to_string(o.width) + "x" + std::to_string(o.height) +
                " out of 200..8000");
  if (series.empty()) throw Error("chart: no series");
  for (const auto& s : series)
    for (const auto* v : {&s.x, &s.y})
      for (double d : *v)
        if (!std::isfinite(d))
          throw Error("chart: series '" + s.label + "' has a non-finite value");
}

// The frame every chart shares: title, legend, value axis with ticks and grid, axis labels.
// Returns the plot area; value_to_y maps a value to its pixel row.
struct Frame {
  int x0, y0, x1, y1;  // plot area
  double lo, hi;       // value axis range
  double ValueToY(double v) const { return y1 - (v - lo) / (hi - lo) * (y1 - y0); }
};

Frame DrawFrame(Image* img, const std::vector<ChartSeries>& series, const ChartOptions& o,
                double vmin, double vmax, int bottom_rows) {
  const int s = std::max(1, o.text_scale);
  const int line = 10 * s;  // one text row with spacing
  int top = 8;
  if (!o.title.empty()) {
    DrawText(img, (o.width - TextWidth(o.title, s)) / 2, top, o.title, kInk, s);
    top += line + 4;
  }
  // Legend: swatches and labels left to right, wrapping.
  int lx = 16;
  for (const auto& se : series) {
    const int w = 3 * s * 4 + TextWidth(se.label, s) + 6 * s;
    if (lx + w > o.width - 16 && lx > 16) {
      lx = 16;
      top += line;
    }
    FillRect(img, lx, top, lx + 7 * s, top + 7 * s, se.color);
    DrawText(img, lx + 10 * s, top, se.label, kInk, s);
    lx += w;
  }
  top += line + 4;
  if (!o.y_label.empty()) {
    DrawText(img, 16, top, o.y_label, kInk, s);
    top += line;
  }
  const std::vector<double> ticks = NiceTicks(std::min(0.0, vmin), vmax);
  const double step = ticks.size() > 1 ? ticks[1] - ticks[0] : 1.0;
  int label_w = 0;
  for (double t : ticks) label_w = std::max(label_w, TextWidth(TickLabel(t, step), s));
  Frame f;
  f.x0 = 16 + label_w + 8;
  f.x1 = o.width - 24;
  f.y0 = top + 4 * s;
  f.y1 = o.height - 8 - bottom_rows * line - (o.x_label.empty() ? 0 : line);
  f.lo = ticks.front();
  f.hi = ticks.back();
  if (f.y1 - f.y0 < 40 || f.x1 - f.x0 < 40) throw Error("chart: too small for its text");
  for (double t : ticks) {
    const int y = static_cast<int>(std::lround(f.ValueToY(t)));
    FillRect(img, f.x0, y, f.x1, y + 1, kGrid);
    const std::string label = TickLabel(t, step);
    DrawText(img, f.x0 - 6 - TextWidth(label, s), y - 7 * s / 2, label, kInk, s);
  }
  FillRect(img, f.x0 - 1, f.y0, f.x0, f.y1 + 1, kAxis);
  FillRect(img, f.x0 - 1, f.y1, f.x1, f.y1 + 1, kAxis);
  if (!o.x_label.empty())
    DrawText(img, (f.x0 + f.x1 - TextWidth(o.x_label, s)) / 2, o.height - 8 - 7 * s, o.x_label,
             kInk, s);
  return f;
}

}  // namespace

Image BarChart(const std::vector<std::string>& categories, const std::vector<ChartSeries>& series,
               const ChartOptions& o) {
  CheckCommon(series, o);
  if (categories.empty()) throw Error("chart: no categories");
  double vmin = 0, vmax = 0;
  for (const auto& s : series) {
    if (s.y.size() != categories.size())
      throw Error("chart: series '" + s.label + "' has " + std::to_string(s.y.size()) +
                  " values for " + std::to_string(categories.size()) + " categories");
    for (double v : s.y) {
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    }
  }
  Image img(o.width, o.height, o.background);
  const Frame f = DrawFrame(&img, series, o, vmin, vmax, 1);
  const double group = static_cast<double>(f.x1 - f.x0) / static_cast<double>(categories.size());
  const double bar = group * 0.8 / static_cast<double>(series.size());
  const double zero = f.ValueToY(0);
  for (std::size_t c = 0; c < categories.size(); ++c) {
    const double gx = f.x0 + group * static_cast<double>(c) + group * 0.1;
    for (std::size_t k = 0; k < series.size(); ++k) {
      const double bx = gx + bar * static_cast<double>(k);
      const double y = f.ValueToY(series[k].y[c]);
      FillRect(&img, static_cast<int>(std::lround(bx)),
               static_cast<int>(std::lround(std::min(y, zero))),
               std::max(static_cast<int>(std::lround(bx + bar)) - 1,
                        static_cast<int>(std::lround(bx)) + 1),
               static_cast<int>(std::lround(std::max(y, zero))), series[k].color);
    }
    // The label at the largest scale that fits its group.
    int s = std::max(1, o.text_scale);
    while (s > 1 && TextWidth(categories[c], s) > group - 2) --s;
    const int cx = static_cast<int>(std::lround(f.x0 + group * (static_cast<double>(c) + 0.5)));
    DrawText(&img, cx - TextWidth(categories[c], s) / 2, f.y1 + 6, categories[c], kInk, s);
  }
  return img;
}

Image LineChart(const std::vector<ChartSeries>& series, const ChartOptions& o) {
  CheckCommon(series, o);
  double xmin = 0, xmax = 0, vmin = 0, vmax = 0;
  bool first = true;
  for (const auto& s : series) {
    if (s.x.size() != s.y.size() || s.x.empty())
      throw Error("chart: series '" + s.label + "' needs as many x as y values, at least one");
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      xmin = first ? s.x[i] : std::min(xmin, s.x[i]);
      xmax = first ? s.x[i] : std::max(xmax, s.x[i]);
      vmin = std::min(vmin, s.y[i]);
      vmax = std::max(vmax, s.y[i]);
      first = false;
    }
  }
  Image img(o.width, o.height, o.background);
  const Frame f = DrawFrame(&img, series, o, vmin, vmax, 1);
  const std::vector<double> xt = NiceTicks(xmin, xmax, std::max(2, (f.x1 - f.x0) / 120));
  const double xlo = xt.front(), xhi = xt.back();
  auto to_x = [&](double x) { return f.x0 + (x - xlo) / (xhi - xlo) * (f.x1 - f.x0); };
  const int ts = std::max(1, o.text_scale);
  for (double t : xt) {
    const int x = static_cast<int>(std::lround(to_x(t)));
    FillRect(&img, x, f.y0, x + 1, f.y1, kGrid);
    FillRect(&img, x, f.y1, x + 1, f.y1 + 5, kAxis);
    const std::string label = TickLabel(t, xt.size() > 1 ? xt[1] - xt[0] : 1.0);
    DrawText(&img, x - TextWidth(label, ts) / 2, f.y1 + 8, label, kInk, ts);
  }
  FillRect(&img, f.x0 - 1, f.y0, f.x0, f.y1 + 1, kAxis);
  for (const auto& s : series) {
    if (s.x.size() == 1) {
      DrawLine(&img, to_x(s.x[0]), f.ValueToY(s.y[0]), to_x(s.x[0]), f.ValueToY(s.y[0]), 4,
               s.color);
      continue;
    }
    for (std::size_t i = 1; i < s.x.size(); ++i)
      DrawLine(&img, to_x(s.x[i - 1]), f.ValueToY(s.y[i - 1]), to_x(s.x[i]), f.ValueToY(s.y[i]), 3,
               s.color);
  }
  return img;
}

}  // namespace ap
