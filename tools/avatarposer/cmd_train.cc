// avatarposer train / export: trains the AvatarPoser network from a JSON config
// (docs/training.md) and exports checkpoints to safetensors (docs/weights-format.md).
#include <iostream>
#include <string>
#include <vector>

#include "command.h"

#ifdef AP_HAVE_TORCH
#include "offline/train/trainer.h"
#endif

namespace {

constexpr const char* kNotBuilt =
    "the trainer was not built (needs libtorch: scripts/install-deps.sh installs libtorch-dev; "
    "rebuild without -DAP_WITH_TORCH=OFF)";

ap::tool::Registration train_reg(
    "train", "Train the AvatarPoser network from a JSON config", [](CLI::App& app) {
      auto config = std::make_shared<std::string>();
      auto sets = std::make_shared<std::vector<std::string>>();
      app.add_option("--config", *config, "training config (configs/avatarposer-paper.json)")
          ->required();
      app.add_option("--set", *sets, "override a config value: section.key=value (repeatable)");
      return [config, sets]() -> int {
#ifdef AP_HAVE_TORCH
        ap::TuneMallocForTraining();
        const ap::TrainConfig cfg = ap::TrainConfig::FromFile(*config, *sets);
        std::unique_ptr<ap::WindowSource> train, val;
        ap::OpenWindowSources(cfg, &train, &val);
        ap::TrainSummary s;
        ap::RunTraining(cfg, *train, val.get(), &s);
        std::cout << "trained iterations " << s.start_iteration << " -> " << s.iterations << ", "
                  << s.ms_per_step << " ms/step, " << s.windows_per_s << " windows/s, loss "
                  << s.first_loss << " -> " << s.last_loss;
        if (s.val_mpjpe_cm >= 0)
          std::cout << ", val MPJPE " << s.val_mpjpe_cm << " cm, MPJRE " << s.val_mpjre_deg
                    << " deg";
        std::cout << "\nmodel: " << cfg.run.out_dir << "/model.safetensors\n";
        return 0;
#else
        (void)config;
        (void)sets;
        std::cerr << "avatarposer train: " << kNotBuilt << "\n";
        return 1;
#endif
      };
    });

ap::tool::Registration export_reg(
    "export", "Export a training checkpoint to a safetensors weights file", [](CLI::App& app) {
      auto dir = std::make_shared<std::string>();
      auto out = std::make_shared<std::string>();
      auto fp16 = std::make_shared<bool>(false);
      app.add_option("--checkpoint", *dir, "checkpoint folder (RUN/checkpoint)")->required();
      app.add_option("--out", *out, "output .safetensors file")->required();
      app.add_flag("--fp16", *fp16, "store the weights as F16");
      return [dir, out, fp16]() -> int {
#ifdef AP_HAVE_TORCH
        ap::ExportCheckpoint(*dir, *out, *fp16);
        std::cout << "wrote " << *out << (*fp16 ? " (F16)" : " (F32)") << "\n";
        return 0;
#else
        (void)dir;
        (void)out;
        (void)fp16;
        std::cerr << "avatarposer export: " << kNotBuilt << "\n";
        return 1;
#endif
      };
    });

}  // namespace
