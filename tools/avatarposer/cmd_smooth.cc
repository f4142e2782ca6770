// avatarposer smooth: chooses a trained model's output filter on validation takes
// (offline/smoothing_search.h) and writes it into a copy of the weights file, where the
// runtime, `run`, `serve`, `eval` and the C API pick it up.
#include <cstdio>
#include <iostream>

#include "command.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "offline/pose_method.h"
#include "offline/smoothing_search.h"

namespace {

struct Args {
  std::string model, data, out, json;
  std::uint64_t split_seed = 0;
  bool uniform = false;
  ap::SmoothingSearchOptions search;
};

nlohmann::json ToJson(const ap::SmoothingSearchResult& r, const Args& a) {
  nlohmann::json c = nlohmann::json::array();
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    const ap::SmoothingCandidate& k = r.candidates[i];
    nlohmann::json t = nlohmann::json::array();
    for (std::size_t w = 0; w < k.per_twist.size(); ++w)
      t.push_back({{"twist_deg", a.search.twists_deg[w]},
                   {"mpjpe_cm", k.per_twist[w].mpjpe_cm},
                   {"mpjve_cms", k.per_twist[w].mpjve_cms},
                   {"jitter", k.per_twist[w].jitter}});
    c.push_back({{"smoothing", ap::SmoothingToString(k.params)},
                 {"stage", i < r.stage1 ? 1 : 2},
                 {"mean_mpjpe_cm", k.mean_mpjpe_cm},
                 {"mean_mpjve_cms", k.mean_mpjve_cms},
                 {"eligible", k.eligible},
                 {"per_twist", t}});
  }
  return {{"model", a.model},
          {"data", a.data},
          {"max_mpjpe_increase", a.search.max_mpjpe_increase},
          {"chosen", ap::SmoothingToString(r.candidates[r.best].params)},
          {"candidates", c}};
}

ap::tool::Registration reg(
    "smooth",
    "Choose a model's output filter on validation takes and write it into the weights file",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      app.add_option("--model", a->model, "weights file (.safetensors)")->required();
      app.add_option("--data", a->data,
                     "validation takes, e.g. data/prepared/p1-train.apds#val (never a test set)")
          ->required();
      app.add_option("--split-seed", a->split_seed, "with PATH#val: the trainer's data.split_seed")
          ->capture_default_str();
      app.add_option("--out", a->out,
                     "write the weights here with the chosen filter in their metadata "
                     "(may be --model itself; without --out only the table is printed)");
      app.add_option("--json", a->json, "also write every candidate's scores as JSON here");
      app.add_option("--min-cutoff-hz", a->search.min_cutoffs_hz, "candidate cutoffs at rest")
          ->delimiter(',')
          ->capture_default_str();
      app.add_option("--beta", a->search.betas, "candidate speed coefficients")
          ->delimiter(',')
          ->capture_default_str();
      app.add_option("--part-cutoff-hz", a->search.part_cutoffs_hz,
                     "stage 2: candidate cutoffs of each body part (trunk, legs, arms), besides "
                     "off, with stage 1's beta")
          ->delimiter(',')
          ->capture_default_str();
      app.add_flag("--uniform", a->uniform,
                   "stage 1 only: one setting for the whole body (no per-part stage)");
      app.add_option("--twist-deg", a->search.twists_deg,
                     "evaluate at these leaf-tracker twists (eval --twist-deg), averaged")
          ->delimiter(',')
          ->capture_default_str();
      app.add_option("--max-mpjpe-increase", a->search.max_mpjpe_increase,
                     "a filter may raise the mean MPJPE by at most this fraction")
          ->capture_default_str();
      app.add_option("-j,--threads", a->search.threads, "worker threads")->capture_default_str();
      app.footer(
          "Example (the shipped model's filter):\n"
          "  avatarposer smooth --model runs/p1-model/model.safetensors "
          "--data data/prepared/p1-train.apds#val --out models/avatarposer.safetensors");
      return [a] {
        if (a->uniform) a->search.part_cutoffs_hz.clear();
        ap::MethodOptions mo;  // the network at the precision its file asks for
        mo.model = a->model;
        const ap::PoseMethod method = ap::MakePoseMethod(mo);
        const ap::DatasetPart data =
            ap::LoadDatasetPart(a->data, ap::kValidationFraction, a->split_seed);
        if (data.sequences.empty())
          throw ap::Error(a->data +
                          ": no sequences to evaluate (that part of the dataset is empty)");
        const ap::SmoothingSearchResult r =
            ap::SearchSmoothing(method.make, *data.data, data.sequences, a->search);
        std::cout << ap::SmoothingSearchTable(r, a->search);
        const ap::SmoothingParams& best = r.candidates[r.best].params;
        std::printf(
            "chosen: %s (mean MPJVE %.3f cm/s against %.3f unfiltered; mean MPJPE %.3f "
            "cm against %.3f)\n",
            ap::SmoothingToString(best).c_str(), r.candidates[r.best].mean_mpjve_cms,
            r.candidates[0].mean_mpjve_cms, r.candidates[r.best].mean_mpjpe_cm,
            r.candidates[0].mean_mpjpe_cm);
        if (!a->json.empty()) {
          ap::WriteFileAtomic(a->json, ToJson(r, *a).dump(2) + "\n");
          std::printf("wrote %s\n", a->json.c_str());
        }
        if (!a->out.empty()) {
          ap::WriteWeightsWithSmoothing(a->model, a->out, best);
          std::printf("wrote %s (metadata smoothing = %s)\n", a->out.c_str(),
                      ap::SmoothingToString(best).c_str());
        }
        return 0;
      };
    });

}  // namespace
