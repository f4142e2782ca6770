// avatarposer eval: the paper's metrics of a pose method on a prepared test set, replayed as a
// live stream through the runtime pipeline, with and without IK (one run of the method: the
// IK pass replays the outputs of the pass without IK).
#include <cstdint>
#include <cstdio>
#include <iostream>

#include "command.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "engine_flags.h"
#include "offline/evaluate.h"
#include "offline/pose_method.h"

namespace {

struct Args {
  std::string data, json, trace;
  ap::tool::MethodFlags method;
  ap::tool::EngineFlags engine{"both"};
  bool per_sequence = false;
  std::size_t max = 0;
  std::uint64_t split_seed = 0;
  double twist_deg = 0;
  int threads = 2;
};

// The passes of --ik (both: without and with the analytic IK), named as in the JSON ("no_ik",
// "ik"), each with the filter of --smoothing.
std::vector<std::pair<std::string, ap::EngineOptions>> Passes(const ap::tool::EngineFlags& flags) {
  ap::tool::EngineFlags f = flags;
  if (f.ik == "both") {
    f.ik = "off";
    const ap::EngineOptions no_ik = f.Options();
    f.ik = "on";
    return {{"no_ik", no_ik}, {"ik", f.Options()}};
  }
  if (f.ik != "off" && f.ik != "on" && f.ik != "analytic" && f.ik != "adam" && f.ik != "lm")
    throw ap::tool::UsageError("--ik must be both, on, off, adam or lm, not '" + f.ik + "'");
  const ap::EngineOptions o = f.Options();
  return {{o.ik ? "ik" : "no_ik", o}};
}

ap::tool::Registration reg(
    "eval", "Evaluate a model on a prepared test set (MPJRE, MPJPE, MPJVE, Jitter, ...)",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      a->method.Add(app);
      app.add_option("--data", a->data,
                     "prepared test set (.apds, from avatarposer prepare); PATH#val scores the "
                     "trainer's validation takes of a training set (PATH#train its training takes)")
          ->required();
      app.add_option("--split-seed", a->split_seed,
                     "with PATH#val / PATH#train: the trainer's data.split_seed")
          ->capture_default_str();
      app.add_option("--json", a->json, "also write the results as JSON here");
      a->engine.Add(app, "both, on, off, adam or lm (on = the analytic solve)");
      app.add_option("--trace", a->trace,
                     "keep this sequence's per-frame MPJPE and H-PE (JSON \"trace\")");
      app.add_flag("--per-sequence", a->per_sequence, "print every sequence's row");
      app.add_option("--twist-deg", a->twist_deg,
                     "robustness test: twist the head and wrist trackers (and the ground "
                     "truth with them) about their bones by DEG * sin(2 pi t / (3 + i) s)")
          ->check(ap::tool::FiniteRange(0.0, 180.0));
      app.add_option("--max-sequences", a->max, "evaluate only the first N sequences");
      app.add_option("-j,--threads", a->threads, "worker threads")->capture_default_str();
      app.footer(
          "Example (protocol P1):\n"
          "  avatarposer eval --model models/avatarposer.safetensors "
          "--data data/prepared/p1-test.apds --json p1.json\n"
          "  avatarposer eval --method knn --knn-data data/prepared/p1-train.apds#train "
          "--data data/prepared/p1-test.apds\n"
          "  avatarposer eval --model runs/p1-model/model.safetensors "
          "--data data/prepared/p1-train.apds#val   # validation");
      return [a] {
        const auto passes = Passes(a->engine);
        const ap::PoseMethod method = ap::MakePoseMethod(a->method.Options(a->engine.Load()));
        std::printf("%s\n", method.description.c_str());
        const ap::DatasetPart data =
            ap::LoadDatasetPart(a->data, ap::kValidationFraction, a->split_seed);
        std::vector<ap::EngineOptions> options;
        for (const auto& p : passes) options.push_back(p.second);
        ap::EvalOptions eo;
        eo.threads = a->threads;
        eo.max_sequences = a->max;
        eo.progress = true;
        eo.trace = a->trace;
        eo.twist_deg = a->twist_deg;
        if (data.sequences.empty())
          throw ap::Error(a->data +
                          ": no sequences to evaluate (that part of the dataset is empty)");
        eo.sequences = data.sequences;
        const std::vector<ap::EvalResult> results =
            ap::Evaluate(method.make, options, *data.data, eo);
        const ap::tool::MethodFlags& m = a->method;
        nlohmann::json json = {{"method", m.method}, {"data", a->data}};
        if (method.kind == ap::MethodKind::kNetwork) json["model"] = m.model;
        if (a->twist_deg != 0) json["twist_deg"] = a->twist_deg;
        if (method.kind == ap::MethodKind::kKnn)
          json.update({{"knn_data", m.knn_data}, {"knn_k", m.knn_k}, {"knn_stride", m.knn_stride}});
        for (std::size_t p = 0; p < passes.size(); ++p) {
          const ap::EvalResult& r = results[p];
          const std::string how =
              r.engine.ik ? "with IK (" + std::string(ap::IkMethodName(r.engine.ik_method)) + ")"
                          : "without IK";
          std::printf(
              "%s on %s, %s, smoothing %s (%zu sequences, %zu frames, %.1f us/frame%s)\n",
              method.label.c_str(), a->data.c_str(), how.c_str(),
              ap::SmoothingToString(r.engine.smoothing.value_or(ap::SmoothingParams{})).c_str(),
              r.sequences.size(), r.mean.frames, r.us_per_frame,
              p ? ", replayed model outputs" : "");
          std::cout << ap::EvalTable(r, a->per_sequence) << "\n";
          json[passes[p].first] = ap::EvalToJson(r, true);
        }
        std::printf("%.1f s in all\n", results.front().seconds);
        if (!a->json.empty()) {
          ap::WriteFileAtomic(a->json, json.dump(2) + "\n");
          std::printf("wrote %s\n", a->json.c_str());
        }
        return 0;
      };
    });

}  // namespace
