// OutputSmoother; see smoothing.h.
#include "runtime/smoothing.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/error.h"
#include "core/rotation.h"

namespace ap {

namespace {
// Weight of the new sample in a first-order low-pass of cutoff fc (Hz) at step dt (s).
double Alpha(double cutoff_hz, double dt_s) {
  const double tau = 1.0 / (2 * kPi * cutoff_hz);
  return 1.0 / (1.0 + tau / dt_s);
}
}  // namespace

void ValidateSmoothing(const SmoothingParams& p, const std::string& where) {
  if (!std::isfinite(p.min_cutoff_hz) || p.min_cutoff_hz < 0)
    throw Error(where + ": smoothing min cutoff must be a finite frequency >= 0 Hz");
  if (!std::isfinite(p.beta) || p.beta < 0)
    throw Error(where + ": smoothing beta must be finite and >= 0");
  if (!std::isfinite(p.d_cutoff_hz) || !(p.d_cutoff_hz > 0))
    throw Error(where + ": smoothing derivative cutoff must be a finite frequency > 0 Hz");
}

SmoothingParams ParseSmoothing(const std::string& text) {
  SmoothingParams p;
  if (text == "off") return p;
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    double x = 0;
    const char* end = item.data() + item.size();
    const auto r = std::from_chars(item.data(), end, x);
    if (item.empty() || r.ec != std::errc() || r.ptr != end)
      throw Error("smoothing '" + text + "': '" + item + "' is not a number (expected off or " +
                  "MIN_HZ,BETA[,D_CUTOFF_HZ])");
    v.push_back(x);
  }
  if (v.size() != 2 && v.size() != 3)
    throw Error("smoothing '" + text + "': expected off or MIN_HZ,BETA[,D_CUTOFF_HZ]");
  p.min_cutoff_hz = v[0];
  p.beta = v[1];
  if (v.size() == 3) p.d_cutoff_hz = v[2];
  ValidateSmoothing(p, "smoothing '" + text + "'");
  return p;
}

std::string SmoothingToString(const SmoothingParams& p) {
  if (!p.enabled()) return "off";
  char buf[96];
  std::snprintf(buf, sizeof buf, "%g,%g,%g", p.min_cutoff_hz, p.beta, p.d_cutoff_hz);
  return buf;
}

OutputSmoother::OutputSmoother(const SmoothingParams& params, int dim)
    : params_(params),
      dim_(dim),
      value_(static_cast<std::size_t>(dim)),
      speed_(static_cast<std::size_t>(dim)) {
  ValidateSmoothing(params, "OutputSmoother");
  if (dim != 132 && dim != 135)
    throw Error("OutputSmoother: " + std::to_string(dim) + " outputs (expected 132 or 135)");
}

void OutputSmoother::Filter(float* out, double dt_s) {
  if (!params_.enabled()) return;
  if (!have_ || !(dt_s > 0)) {
    for (int i = 0; i < dim_; ++i) value_[i] = out[i];
    std::fill(speed_.begin(), speed_.end(), 0.0);
    have_ = true;
    return;
  }
  const double a_speed = Alpha(params_.d_cutoff_hz, dt_s);
  for (int g = 0; g < dim_; g += 6) {
    const int n = std::min(6, dim_ - g);  // 6D rotation, or the 3-value pelvis offset
    double speed2 = 0;
    for (int i = g; i < g + n; ++i) {
      speed_[i] += a_speed * ((out[i] - value_[i]) / dt_s - speed_[i]);
      speed2 += speed_[i] * speed_[i];
    }
    const double a = Alpha(params_.min_cutoff_hz + params_.beta * std::sqrt(speed2), dt_s);
    for (int i = g; i < g + n; ++i) {
      value_[i] += a * (out[i] - value_[i]);
      out[i] = static_cast<float>(value_[i]);
    }
  }
}

}  // namespace ap
