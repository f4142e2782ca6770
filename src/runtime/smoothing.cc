// OutputSmoother; see smoothing.h.
#include "runtime/smoothing.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/error.h"
#include "core/rotation.h"
#include "runtime/parse_double.h"

namespace ap {

namespace {
// Weight of the new sample in a first-order low-pass of cutoff fc (Hz) at step dt (s).
double Alpha(double cutoff_hz, double dt_s) {
  const double tau = 1.0 / (2 * kPi * cutoff_hz);
  return 1.0 / (1.0 + tau / dt_s);
}

constexpr const char* kForm =
    "expected off, MIN_HZ,BETA[,D_CUTOFF_HZ], or PART=that items "
    "after ';' (PART trunk, legs or arms)";

// "off" or "MIN_HZ,BETA[,D_CUTOFF_HZ]"; `text` names the whole string in errors.
OneEuroParams ParseOneEuro(const std::string& item, const std::string& text) {
  OneEuroParams p;
  if (item == "off") return p;
  std::vector<double> v;
  std::stringstream ss(item);
  std::string num;
  while (std::getline(ss, num, ',')) {
    double x = 0;
    if (num.empty() || !ParseDouble(num, &x))
      throw Error("smoothing '" + text + "': '" + num + "' is not a number (" + kForm + ")");
    v.push_back(x);
  }
  if (v.size() != 2 && v.size() != 3)
    throw Error("smoothing '" + text + "': '" + item + "' is not a setting (" + kForm + ")");
  p.min_cutoff_hz = v[0];
  p.beta = v[1];
  if (v.size() == 3) p.d_cutoff_hz = v[2];
  ValidateSmoothing(p, "smoothing '" + text + "'");
  return p;
}
}  // namespace

BodyPart BodyPartOfJoint(int joint) {
  switch (joint) {
    case 0:
    case 3:
    case 6:
    case 9:
    case 12:
    case 15:  // pelvis, spines, neck, head
      return BodyPart::kTrunk;
    case 1:
    case 2:
    case 4:
    case 5:
    case 7:
    case 8:
    case 10:
    case 11:  // hips to feet
      return BodyPart::kLegs;
    default:  // collars, shoulders, elbows, wrists
      return BodyPart::kArms;
  }
}

const char* BodyPartName(BodyPart part) {
  switch (part) {
    case BodyPart::kTrunk:
      return "trunk";
    case BodyPart::kLegs:
      return "legs";
    default:
      return "arms";
  }
}

bool SmoothingParams::enabled() const {
  return std::any_of(part.begin(), part.end(), [](const OneEuroParams& p) { return p.enabled(); });
}

void ValidateSmoothing(const OneEuroParams& p, const std::string& where) {
  if (!std::isfinite(p.min_cutoff_hz) || p.min_cutoff_hz < 0)
    throw Error(where + ": smoothing min cutoff must be a finite frequency >= 0 Hz");
  if (!std::isfinite(p.beta) || p.beta < 0)
    throw Error(where + ": smoothing beta must be finite and >= 0");
  if (!std::isfinite(p.d_cutoff_hz) || !(p.d_cutoff_hz > 0))
    throw Error(where + ": smoothing derivative cutoff must be a finite frequency > 0 Hz");
}

void ValidateSmoothing(const SmoothingParams& p, const std::string& where) {
  for (int b = 0; b < kBodyParts; ++b)
    ValidateSmoothing(p.part[b], where + " (" + BodyPartName(static_cast<BodyPart>(b)) + ")");
}

SmoothingParams ParseSmoothing(const std::string& text) {
  SmoothingParams p;
  std::stringstream ss(text);
  std::string item;
  bool first = true;
  std::array<bool, kBodyParts> seen{};
  while (std::getline(ss, item, ';')) {
    const std::size_t eq = item.find('=');
    if (eq == std::string::npos) {
      if (!first)
        throw Error("smoothing '" + text + "': '" + item + "' names no part (" + kForm + ")");
      p = SmoothingParams::All(ParseOneEuro(item, text));
    } else {
      const std::string name = item.substr(0, eq);
      int b = 0;
      while (b < kBodyParts && name != BodyPartName(static_cast<BodyPart>(b))) ++b;
      if (b == kBodyParts)
        throw Error("smoothing '" + text + "': '" + name + "' is not a body part (" + kForm + ")");
      if (seen[b]) throw Error("smoothing '" + text + "': " + name + " is set twice");
      seen[b] = true;
      p.part[b] = ParseOneEuro(item.substr(eq + 1), text);
    }
    first = false;
  }
  if (first) throw Error("smoothing '" + text + "': empty (" + kForm + ")");
  return p;
}

std::string OneEuroToString(const OneEuroParams& p) {
  if (!p.enabled()) return "off";
  char buf[96];
  std::snprintf(buf, sizeof buf, "%g,%g,%g", p.min_cutoff_hz, p.beta, p.d_cutoff_hz);
  return buf;
}

std::string SmoothingToString(const SmoothingParams& p) {
  const auto same = [&](const OneEuroParams& q) { return q == p.part[0]; };
  if (std::all_of(p.part.begin(), p.part.end(), same)) return OneEuroToString(p.part[0]);
  std::string s;
  for (int b = 0; b < kBodyParts; ++b)
    s += std::string(b ? ";" : "") + BodyPartName(static_cast<BodyPart>(b)) + "=" +
         OneEuroToString(p.part[b]);
  return s;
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
  for (int g = 0; g < dim_; g += 6) {
    // A joint's 6D rotation, or the 3-value pelvis offset (trunk).
    const int n = std::min(6, dim_ - g);
    const OneEuroParams& p = params_[g < 132 ? BodyPartOfJoint(g / 6) : BodyPart::kTrunk];
    if (!p.enabled()) continue;
    const double a_speed = Alpha(p.d_cutoff_hz, dt_s);
    double speed2 = 0;
    for (int i = g; i < g + n; ++i) {
      speed_[i] += a_speed * ((out[i] - value_[i]) / dt_s - speed_[i]);
      speed2 += speed_[i] * speed_[i];
    }
    const double a = Alpha(p.min_cutoff_hz + p.beta * std::sqrt(speed2), dt_s);
    for (int i = g; i < g + n; ++i) {
      value_[i] += a * (out[i] - value_[i]);
      out[i] = static_cast<float>(value_[i]);
    }
  }
}

}  // namespace ap
