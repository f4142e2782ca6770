// The output filter of the pose engine: a One Euro filter (Casiez, Roussel and Vogel, CHI 2012)
// on the per-frame model's outputs, before forward kinematics and IK. Each joint's 6D rotation
// (and the regressed pelvis offset) is one group: its speed sets the group's cutoff, so a joint
// at rest is smoothed hard (less jitter) and a fast one hardly (little lag). The arms still end
// on the tracked hands: IK runs after the filter.
#pragma once

#include <string>
#include <vector>

namespace ap {

struct SmoothingParams {
  double min_cutoff_hz = 0;  // cutoff at rest; 0: the filter is off
  double beta = 0;           // cutoff grows by beta * speed (6D units or metres per second)
  double d_cutoff_hz = 1;    // cutoff of the speed estimate
  bool enabled() const { return min_cutoff_hz > 0; }
};

// "off", or "MIN_HZ,BETA[,D_CUTOFF_HZ]"; throws ap::Error saying what is wrong. ToString gives
// the same form back ("off" when disabled).
SmoothingParams ParseSmoothing(const std::string& text);
std::string SmoothingToString(const SmoothingParams& p);
// Throws ap::Error when a value is negative, not finite, or d_cutoff_hz is not positive.
void ValidateSmoothing(const SmoothingParams& p, const std::string& where);

class OutputSmoother {
 public:
  // dim: 132 (22 x 6D) or 135 (then the pelvis offset, 3 values, is a group of its own).
  OutputSmoother(const SmoothingParams& params, int dim);
  // Filters one frame in place; dt_s is the time since the previous frame. The first frame
  // after construction or Reset passes through.
  void Filter(float* out, double dt_s);
  void Reset() { have_ = false; }

 private:
  SmoothingParams params_;
  int dim_;
  bool have_ = false;
  std::vector<double> value_, speed_;  // filtered output and filtered derivative per value
};

}  // namespace ap
