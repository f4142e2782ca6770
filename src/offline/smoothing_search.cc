// The output-filter search; see smoothing_search.h.
#include "offline/smoothing_search.h"

#include <cstdio>
#include <sstream>

#include "core/error.h"
#include "core/safetensors.h"

namespace ap {

SmoothingSearchResult SearchSmoothing(const FrameModelFactory& make_model, const Dataset& data,
                                      const std::vector<std::size_t>& sequences,
                                      const SmoothingSearchOptions& options) {
  if (options.min_cutoffs_hz.empty() || options.betas.empty())
    throw Error("smoothing search: the grid of cutoffs and betas is empty");
  if (options.twists_deg.empty()) throw Error("smoothing search: no twist to evaluate at");
  if (!(options.max_mpjpe_increase >= 0))
    throw Error("smoothing search: max_mpjpe_increase must be >= 0");
  SmoothingSearchResult r;
  r.candidates.push_back({});  // off
  for (double fc : options.min_cutoffs_hz)
    for (double beta : options.betas) {
      SmoothingCandidate c;
      c.params = {fc, beta, options.d_cutoff_hz};
      ValidateSmoothing(c.params, "smoothing search");
      if (!c.params.enabled())
        throw Error("smoothing search: a min cutoff of 0 Hz is the filter off, already scored");
      r.candidates.push_back(c);
    }
  std::vector<EngineOptions> passes;
  for (const SmoothingCandidate& c : r.candidates) {
    EngineOptions e;
    e.smoothing = c.params;
    passes.push_back(e);
  }
  for (double twist : options.twists_deg) {
    EvalOptions eo;
    eo.threads = options.threads;
    eo.sequences = sequences;
    eo.twist_deg = twist;
    const std::vector<EvalResult> res = Evaluate(make_model, passes, data, eo);
    for (std::size_t i = 0; i < res.size(); ++i) r.candidates[i].per_twist.push_back(res[i].mean);
  }
  const double n = static_cast<double>(options.twists_deg.size());
  for (SmoothingCandidate& c : r.candidates) {
    for (const SequenceMetrics& m : c.per_twist) {
      c.mean_mpjpe_cm += m.mpjpe_cm / n;
      c.mean_mpjve_cms += m.mpjve_cms / n;
    }
  }
  const double limit = r.candidates[0].mean_mpjpe_cm * (1 + options.max_mpjpe_increase);
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    SmoothingCandidate& c = r.candidates[i];
    c.eligible = i == 0 || c.mean_mpjpe_cm <= limit;
    if (c.eligible && c.mean_mpjve_cms < r.candidates[r.best].mean_mpjve_cms) r.best = i;
  }
  return r;
}

std::string SmoothingSearchTable(const SmoothingSearchResult& r,
                                 const SmoothingSearchOptions& options) {
  std::ostringstream o;
  char buf[160];
  o << "filter (min Hz, beta, d Hz)   ";
  for (double t : options.twists_deg) {
    std::snprintf(buf, sizeof buf, " twist %-3g MPJPE/MPJVE", t);
    o << buf;
  }
  o << "   mean MPJPE  mean MPJVE\n";
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    const SmoothingCandidate& c = r.candidates[i];
    std::snprintf(buf, sizeof buf, "%-28s", SmoothingToString(c.params).c_str());
    o << buf;
    for (const SequenceMetrics& m : c.per_twist) {
      std::snprintf(buf, sizeof buf, "   %8.2f / %8.2f", m.mpjpe_cm, m.mpjve_cms);
      o << buf;
    }
    std::snprintf(buf, sizeof buf, "   %10.3f  %10.3f%s%s\n", c.mean_mpjpe_cm, c.mean_mpjve_cms,
                  c.eligible ? "" : "   (MPJPE over the limit)", i == r.best ? "   <- chosen" : "");
    o << buf;
  }
  return o.str();
}

void WriteWeightsWithSmoothing(const std::string& in, const std::string& out,
                               const SmoothingParams& p) {
  ValidateSmoothing(p, out);
  const SafeTensors st = SafeTensors::Load(in);
  SafeTensorsWriter w;
  for (const auto& [key, value] : st.metadata()) w.SetMetadata(key, value);
  w.SetMetadata("smoothing", SmoothingToString(p));
  for (const std::string& name : st.Names()) {
    const SafeTensors::Entry& e = st.Info(name);
    // F16 survives the float round trip exactly; BF16 is widened to F32 (the writer's types).
    const TensorDType dtype = e.dtype == TensorDType::kF16 ? TensorDType::kF16 : TensorDType::kF32;
    w.Add(name, e.shape, st.Floats(name).data(), dtype);
  }
  w.Write(out);
}

}  // namespace ap
