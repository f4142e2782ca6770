// The output-filter search; see smoothing_search.h.
#include "offline/smoothing_search.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/error.h"
#include "core/safetensors.h"
#include "runtime/network.h"
#include "runtime/weights_metadata.h"

namespace ap {

namespace {
// Scores candidates [from, end) of r by evaluating them with IK at every twist.
void Score(const FrameModelFactory& make_model, const Dataset& data,
           const std::vector<std::size_t>& sequences, const SmoothingSearchOptions& options,
           std::size_t from, SmoothingSearchResult* r) {
  std::vector<EngineOptions> passes;
  for (std::size_t i = from; i < r->candidates.size(); ++i) {
    EngineOptions e;
    e.smoothing = r->candidates[i].params;
    passes.push_back(e);
  }
  if (passes.empty()) return;
  const double n = static_cast<double>(options.twists_deg.size());
  for (double twist : options.twists_deg) {
    EvalOptions eo;
    eo.threads = options.threads;
    eo.sequences = sequences;
    eo.twist_deg = twist;
    const std::vector<EvalResult> res = Evaluate(make_model, passes, data, eo);
    for (std::size_t i = 0; i < res.size(); ++i) {
      SmoothingCandidate& c = r->candidates[from + i];
      c.per_twist.push_back(res[i].mean);
      c.mean_mpjpe_cm += res[i].mean.mpjpe_cm / n;
      c.mean_mpjve_cms += res[i].mean.mpjve_cms / n;
    }
  }
}

// Marks the eligible candidates (against candidates[0], "off") and chooses among them.
void Choose(const SmoothingSearchOptions& options, SmoothingSearchResult* r) {
  const double limit = r->candidates[0].mean_mpjpe_cm * (1 + options.max_mpjpe_increase);
  r->best = 0;
  for (std::size_t i = 0; i < r->candidates.size(); ++i) {
    SmoothingCandidate& c = r->candidates[i];
    c.eligible = i == 0 || c.mean_mpjpe_cm <= limit;
    if (c.eligible && c.mean_mpjve_cms < r->candidates[r->best].mean_mpjve_cms) r->best = i;
  }
}

void AddCandidate(const SmoothingParams& p, SmoothingSearchResult* r) {
  ValidateSmoothing(p, "smoothing search");
  for (const SmoothingCandidate& c : r->candidates)
    if (c.params == p) return;  // scored already
  SmoothingCandidate c;
  c.params = p;
  r->candidates.push_back(c);
}
}  // namespace

SmoothingSearchResult SearchSmoothing(const FrameModelFactory& make_model, const Dataset& data,
                                      const std::vector<std::size_t>& sequences,
                                      const SmoothingSearchOptions& options) {
  if (options.min_cutoffs_hz.empty() || options.betas.empty())
    throw Error("smoothing search: the grid of cutoffs and betas is empty");
  if (options.twists_deg.empty()) throw Error("smoothing search: no twist to evaluate at");
  if (!(options.max_mpjpe_increase >= 0))
    throw Error("smoothing search: max_mpjpe_increase must be >= 0");
  for (double fc : options.part_cutoffs_hz)
    if (!(fc > 0) || !std::isfinite(fc))
      throw Error(
          "smoothing search: a part cutoff must be a finite frequency > 0 Hz (off is "
          "always among the parts' settings)");
  SmoothingSearchResult r;
  r.candidates.push_back({});  // off
  for (double fc : options.min_cutoffs_hz)
    for (double beta : options.betas) {
      const OneEuroParams p{fc, beta, options.d_cutoff_hz};
      if (!p.enabled())
        throw Error("smoothing search: a min cutoff of 0 Hz is the filter off, already scored");
      AddCandidate(SmoothingParams::All(p), &r);
    }
  Score(make_model, data, sequences, options, 0, &r);
  Choose(options, &r);
  r.stage1 = r.candidates.size();
  if (options.part_cutoffs_hz.empty()) return r;

  // Stage 2: a cutoff per part, with stage 1's beta and derivative cutoff.
  const OneEuroParams base = r.candidates[r.best].params.part[0];
  std::vector<OneEuroParams> settings = {OneEuroParams{}};  // off
  for (double fc : options.part_cutoffs_hz)
    settings.push_back({fc, base.enabled() ? base.beta : 0, options.d_cutoff_hz});
  for (const OneEuroParams& trunk : settings)
    for (const OneEuroParams& legs : settings)
      for (const OneEuroParams& arms : settings)
        AddCandidate(SmoothingParams({trunk, legs, arms}), &r);
  Score(make_model, data, sequences, options, r.stage1, &r);
  Choose(options, &r);
  return r;
}

std::string SmoothingSearchTable(const SmoothingSearchResult& r,
                                 const SmoothingSearchOptions& options, std::size_t stage2_rows) {
  std::ostringstream o;
  char buf[200];
  const auto row = [&](std::size_t i) {
    const SmoothingCandidate& c = r.candidates[i];
    std::snprintf(buf, sizeof buf, "%-40s", SmoothingToString(c.params).c_str());
    o << buf;
    for (const SequenceMetrics& m : c.per_twist) {
      std::snprintf(buf, sizeof buf, "   %8.2f / %8.2f", m.mpjpe_cm, m.mpjve_cms);
      o << buf;
    }
    std::snprintf(buf, sizeof buf, "   %10.3f  %10.3f%s%s\n", c.mean_mpjpe_cm, c.mean_mpjve_cms,
                  c.eligible ? "" : "   (MPJPE over the limit)", i == r.best ? "   <- chosen" : "");
    o << buf;
  };
  o << "filter (min Hz, beta, d Hz)             ";
  for (double t : options.twists_deg) {
    std::snprintf(buf, sizeof buf, " twist %-3g MPJPE/MPJVE", t);
    o << buf;
  }
  o << "   mean MPJPE  mean MPJVE\n";
  for (std::size_t i = 0; i < r.stage1; ++i) row(i);
  if (r.candidates.size() == r.stage1) return o.str();
  std::vector<std::size_t> stage2;
  for (std::size_t i = r.stage1; i < r.candidates.size(); ++i)
    if (r.candidates[i].eligible) stage2.push_back(i);
  std::sort(stage2.begin(), stage2.end(), [&](std::size_t a, std::size_t b) {
    return r.candidates[a].mean_mpjve_cms < r.candidates[b].mean_mpjve_cms;
  });
  std::snprintf(
      buf, sizeof buf, "per part (%zu combinations, %zu within the MPJPE limit; the best %zu):\n",
      r.candidates.size() - r.stage1, stage2.size(), std::min(stage2_rows, stage2.size()));
  o << buf;
  for (std::size_t k = 0; k < stage2.size() && k < stage2_rows; ++k) row(stage2[k]);
  return o.str();
}

void WriteWeightsWithSmoothing(const std::string& in, const std::string& out,
                               const SmoothingParams& p) {
  ValidateSmoothing(p, out);
  RewriteWeights(in, out, {SmoothingEntry(p)});
}

}  // namespace ap
