// The main of every benchmark binary here: Google Benchmark's console output, and with
// --benchmark_repetitions=N (make bench uses 3) each benchmark's aggregates (median, mean,
// stddev, cv) in place of its N runs, then a closing table of every figure as the median and the
// range (min..max) of the N runs: one run of a busy machine can be 15% off.
#pragma once

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace ap::bench {

// The median and the range of a figure's runs.
struct Spread {
  double median = 0, min = 0, max = 0;
  std::size_t runs = 0;
};
inline Spread SpreadOf(std::vector<double> v) {
  Spread s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  s.median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  s.min = v.front();
  s.max = v.back();
  s.runs = n;
  return s;
}

class Reporter : public benchmark::ConsoleReporter {
 public:
  explicit Reporter(bool color) : ConsoleReporter(color ? OO_ColorTabular : OO_Tabular) {}

  // Debian 12's libbenchmark is built without NDEBUG, so the context says "***WARNING***
  // Library was built as DEBUG. Timings may be affected." That is the library's own code: what it
  // runs before and after each timed batch of iterations (the run's set-up, timers, reporting).
  // The timed loop itself, `for (auto _ : state)`, is inline in benchmark.h and compiled here
  // with our Release flags (-O3 -DNDEBUG), as is everything it times. The line is dropped.
  bool ReportContext(const Context& context) override {
    std::ostream* err = &GetErrorStream();
    std::ostringstream text;
    SetErrorStream(&text);
    const bool ok = ConsoleReporter::ReportContext(context);
    SetErrorStream(err);
    std::string s = text.str();
    const std::string debug =
        "***WARNING*** Library was built as DEBUG. Timings may be affected.\n";
    if (const auto at = s.find(debug); at != std::string::npos) s.erase(at, debug.size());
    *err << s;
    return ok;
  }

  // Repeated benchmarks: their aggregates shown, their runs kept for the closing table.
  void ReportRuns(const std::vector<Run>& runs) override {
    std::vector<Run> shown;
    for (const Run& r : runs) {
      if (r.repetitions <= 1) {
        shown.push_back(r);
        continue;
      }
      if (r.run_type == Run::RT_Aggregate) {
        shown.push_back(r);
      } else if (!r.error_occurred) {
        const std::string name = r.run_name.str();
        if (figures_.find(name) == figures_.end()) order_.push_back(name);
        Figure& f = figures_[name];
        f.unit = benchmark::GetTimeUnitString(r.time_unit);
        f.values["cpu_time"].push_back(r.GetAdjustedCPUTime());
        f.values["real_time"].push_back(r.GetAdjustedRealTime());
        for (const auto& [counter, c] : r.counters) f.values[counter].push_back(c.value);
      }
    }
    if (!shown.empty()) ConsoleReporter::ReportRuns(shown);
  }

  void Finalize() override {
    ConsoleReporter::Finalize();
    if (order_.empty()) return;
    std::FILE* out = stdout;
    std::fflush(out);
    std::fprintf(out, "\nmedian [min..max] of %zu runs each\n",
                 SpreadOf(figures_[order_[0]].values["cpu_time"]).runs);
    for (const std::string& name : order_) {
      const Figure& f = figures_[name];
      std::fprintf(out, "  %s\n", name.c_str());
      for (const auto& [what, v] : f.values) {
        const Spread s = SpreadOf(v);
        const std::string unit = what == "cpu_time" || what == "real_time" ? " " + f.unit : "";
        std::fprintf(out, "    %-16s %12.6g [%.6g..%.6g]%s\n", what.c_str(), s.median, s.min, s.max,
                     unit.c_str());
      }
    }
  }

 private:
  struct Figure {
    std::string unit;
    std::map<std::string, std::vector<double>> values;  // cpu_time and each counter, per run
  };
  std::map<std::string, Figure> figures_;
  std::vector<std::string> order_;  // benchmark names in the order they ran
};

// Google Benchmark's main with the Reporter above.
inline int Main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  Reporter reporter(::isatty(1) != 0);
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}

}  // namespace ap::bench
