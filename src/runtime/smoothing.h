// The output filter of the pose engine: a One Euro filter (Casiez, Roussel and Vogel, CHI 2012)
// on the per-frame model's outputs, before forward kinematics and IK. Each joint's 6D rotation
// (and the regressed pelvis offset) is one group: its speed sets the group's cutoff, so a joint
// at rest is smoothed hard (less jitter) and a fast one hardly (little lag). Each body part
// (trunk, legs, arms) has its own setting. The arms still end on the tracked hands: IK runs
// after the filter.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace ap {

// One One Euro filter setting.
struct OneEuroParams {
  double min_cutoff_hz = 0;  // cutoff at rest; 0: the filter is off
  double beta = 0;           // cutoff grows by beta * speed (6D units or metres per second)
  double d_cutoff_hz = 1;    // cutoff of the speed estimate
  bool enabled() const { return min_cutoff_hz > 0; }
  // The same filter: both off (whatever their other values), or all values equal.
  bool operator==(const OneEuroParams& o) const {
    if (!enabled() || !o.enabled()) return enabled() == o.enabled();
    return min_cutoff_hz == o.min_cutoff_hz && beta == o.beta && d_cutoff_hz == o.d_cutoff_hz;
  }
};

// The parts of the body that get a setting each. Trunk: pelvis (the global orientation and the
// pelvis offset), spine1-3, neck, head. Legs: hips, knees, ankles, feet. Arms: collars,
// shoulders, elbows, wrists.
enum class BodyPart { kTrunk = 0, kLegs = 1, kArms = 2 };
constexpr int kBodyParts = 3;
BodyPart BodyPartOfJoint(int joint);      // SMPL joint 0..21
const char* BodyPartName(BodyPart part);  // "trunk", "legs", "arms"

// The filter of each body part.
struct SmoothingParams {
  std::array<OneEuroParams, kBodyParts> part;  // by BodyPart
  SmoothingParams() = default;                 // off
  explicit SmoothingParams(const std::array<OneEuroParams, kBodyParts>& parts) : part(parts) {}
  static SmoothingParams All(const OneEuroParams& p) { return SmoothingParams({p, p, p}); }
  const OneEuroParams& operator[](BodyPart b) const { return part[static_cast<int>(b)]; }
  OneEuroParams& operator[](BodyPart b) { return part[static_cast<int>(b)]; }
  bool enabled() const;  // any part filtered
  bool operator==(const SmoothingParams& o) const { return part == o.part; }
};

// Text form: "off"; "MIN_HZ,BETA[,D_CUTOFF_HZ]" for every part; or that (optional) followed by
// ";PART=SETTING" items, PART trunk, legs or arms and SETTING off or MIN_HZ,BETA[,D_CUTOFF_HZ]
// ("24,0,1;legs=8,0,1"). Throws ap::Error saying what is wrong. ToString gives a form Parse
// reads back: one setting when all parts share it, else "trunk=...;legs=...;arms=...".
SmoothingParams ParseSmoothing(const std::string& text);
std::string SmoothingToString(const SmoothingParams& p);
std::string OneEuroToString(const OneEuroParams& p);  // "off" or "MIN_HZ,BETA,D_CUTOFF_HZ"
// Throws ap::Error when a value is negative, not finite, or d_cutoff_hz is not positive.
void ValidateSmoothing(const OneEuroParams& p, const std::string& where);
void ValidateSmoothing(const SmoothingParams& p, const std::string& where);

class OutputSmoother {
 public:
  // dim: 132 (22 x 6D) or 135 (then the pelvis offset, 3 values, is a group of its own, in the
  // trunk).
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
