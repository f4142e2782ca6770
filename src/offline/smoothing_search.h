// Chooses the output filter of a trained model on validation takes (runtime/smoothing.h): every
// candidate One Euro filter is scored through the runtime pipeline with IK (offline/evaluate.h,
// the model runs once per twist; the candidates replay its outputs), on the recorded inputs and
// on twisted ones. Stage 1 scores one setting for the whole body (the grid of cutoffs and
// betas); stage 2 every combination of one cutoff per body part (trunk, legs, arms) from
// part_cutoffs_hz or off, with stage 1's beta and derivative cutoff. The rule, over both: the
// lowest mean MPJVE among the filters whose mean MPJPE is at most max_mpjpe_increase above the
// unfiltered model's ("off" always qualifies).
#pragma once

#include <string>
#include <vector>

#include "offline/evaluate.h"

namespace ap {

struct SmoothingSearchOptions {
  std::vector<double> min_cutoffs_hz = {4, 6, 8, 10, 12, 16, 20, 24, 32};
  std::vector<double> betas = {0, 1, 3, 10};
  double d_cutoff_hz = 1;
  std::vector<double> part_cutoffs_hz = {4, 6, 8, 12, 16, 24, 32};  // empty: no stage 2
  std::vector<double> twists_deg = {0, 30, 60};  // EvalOptions::twist_deg of each evaluation
  double max_mpjpe_increase = 0.01;              // relative, of the mean over the twists
  int threads = 2;
};

struct SmoothingCandidate {
  SmoothingParams params;                  // candidates[0] is "off"
  std::vector<SequenceMetrics> per_twist;  // with IK, in the order of twists_deg
  double mean_mpjpe_cm = 0, mean_mpjve_cms = 0;
  bool eligible = false;  // within max_mpjpe_increase of "off"
};

struct SmoothingSearchResult {
  std::vector<SmoothingCandidate> candidates;  // stage 1's, then stage 2's (not repeating any)
  std::size_t stage1 = 0;                      // how many are stage 1's
  std::size_t best = 0;
};

// Throws ap::Error for an empty grid or twist list, a bad filter value, or what Evaluate throws.
SmoothingSearchResult SearchSmoothing(const FrameModelFactory& make_model, const Dataset& data,
                                      const std::vector<std::size_t>& sequences,
                                      const SmoothingSearchOptions& options = {});

// A table of stage 1's candidates and stage 2's best `stage2_rows` eligible ones, the chosen one
// marked.
std::string SmoothingSearchTable(const SmoothingSearchResult& r,
                                 const SmoothingSearchOptions& options,
                                 std::size_t stage2_rows = 15);

// Copies a weights file with its metadata "smoothing" set to p (tensors unchanged, bit for bit
// for F32 and F16). The copy is written atomically; `in` may equal `out`. Throws ap::Error
// naming the file when it cannot be read or written.
void WriteWeightsWithSmoothing(const std::string& in, const std::string& out,
                               const SmoothingParams& p);

}  // namespace ap
