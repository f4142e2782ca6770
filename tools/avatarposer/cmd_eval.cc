// avatarposer eval: the paper's metrics of a model on a prepared test set, replayed as a live
// stream through the runtime pipeline, with and without IK.
#include <cstdio>
#include <fstream>
#include <iostream>

#include "command.h"
#include "core/error.h"
#include "offline/evaluate.h"
#include "runtime/network_model.h"

namespace {
ap::tool::Registration reg(
    "eval", "Evaluate a model on a prepared test set (MPJRE, MPJPE, MPJVE, Jitter, ...)",
    [](CLI::App& app) {
      struct Args {
        std::string model, data, json, ik = "both";
        bool per_sequence = false;
        std::size_t max = 0;
        int threads = 2;
      };
      auto a = std::make_shared<Args>();
      app.add_option("--model", a->model, "weights file (.safetensors)")->required();
      app.add_option("--data", a->data, "prepared test set (.apds, from avatarposer prepare)")
          ->required();
      app.add_option("--json", a->json, "also write the results as JSON here");
      app.add_option("--ik", a->ik, "both, on, off, adam or lm (on = the analytic solve)")
          ->capture_default_str();
      app.add_flag("--per-sequence", a->per_sequence, "print every sequence's row");
      app.add_option("--max-sequences", a->max, "evaluate only the first N sequences");
      app.add_option("-j,--threads", a->threads, "worker threads")->capture_default_str();
      app.footer(
          "Example (protocol P1):\n"
          "  avatarposer eval --model models/avatarposer.safetensors "
          "--data data/prepared/p1-test.apds --json p1.json");
      return [a] {
        const ap::PoseNetwork net = ap::PoseNetwork::Load(a->model);
        const auto data = ap::Dataset::Load(a->data);
        std::vector<std::pair<std::string, ap::EngineOptions>> runs;
        ap::EngineOptions with_ik, no_ik;
        no_ik.ik = false;
        if (a->ik == "both") {
          runs = {{"no_ik", no_ik}, {"ik", with_ik}};
        } else if (a->ik == "off") {
          runs = {{"no_ik", no_ik}};
        } else if (a->ik == "on" || a->ik == "analytic" || a->ik == "adam" || a->ik == "lm") {
          if (a->ik == "adam") with_ik.ik_method = ap::IkMethod::kAdam;
          if (a->ik == "lm") with_ik.ik_method = ap::IkMethod::kLevenbergMarquardt;
          runs = {{"ik", with_ik}};
        } else {
          throw ap::Error("--ik must be both, on, off, adam or lm, not '" + a->ik + "'");
        }
        std::string json = "{\n\"model\": \"" + a->model + "\",\n\"data\": \"" + a->data + "\"";
        for (const auto& [name, opts] : runs) {
          const ap::EngineOptions o = opts;
          const ap::EvalResult r = ap::Evaluate(
              [&net, o] {
                return std::make_unique<ap::PoseEngine>(
                    std::make_unique<ap::NetworkFrameModel>(net), o);
              },
              *data, a->threads, a->max, true);
          std::printf("%s on %s, %s (%zu sequences, %zu frames, %.1f us/frame, %.1f s)\n",
                      a->model.c_str(), a->data.c_str(),
                      name == "ik"
                          ? ("with IK (" + std::string(ap::IkMethodName(o.ik_method)) + ")").c_str()
                          : "without IK",
                      r.sequences.size(), r.mean.frames, r.us_per_frame, r.seconds);
          std::cout << ap::EvalTable(r, a->per_sequence) << "\n";
          json += ",\n\"" + name + "\": " + ap::EvalJson(r, true);
        }
        json += "\n}\n";
        if (!a->json.empty()) {
          const std::string tmp = a->json + ".tmp";
          {
            std::ofstream out(tmp);
            out << json;
            if (!out) throw ap::Error(a->json + ": cannot write");
          }
          if (std::rename(tmp.c_str(), a->json.c_str()) != 0)
            throw ap::Error(a->json + ": cannot write");
          std::printf("wrote %s\n", a->json.c_str());
        }
        return 0;
      };
    });
}  // namespace
