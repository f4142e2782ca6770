// avatarposer train / export: trains the AvatarPoser network from a JSON config
// (docs/training.md) and exports checkpoints to safetensors (docs/weights-format.md).
// Only the avatarposer-train binary links libtorch (about 290 shared libraries, which would cost
// every other command most of a second and 150 MB at start): built into `avatarposer`, these two
// commands parse their flags and then hand the same command to avatarposer-train beside it.
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "command.h"
#include "core/error.h"
#include "offline/local_ranks.h"

#ifdef AP_HAVE_TORCH
#include "offline/train/trainer.h"
#endif

namespace {

constexpr const char* kNotBuilt =
    "the trainer was not built (needs libtorch: scripts/install-deps.sh installs libtorch-dev; "
    "rebuild without -DAP_WITH_TORCH=OFF)";

#ifndef AP_HAVE_TORCH
// Replaces this process by avatarposer-train (beside this program) running `args`; returns 1
// with the reason when it cannot.
int HandOver(const std::string& command, const std::vector<std::string>& args) {
  const std::string trainer =
      (std::filesystem::path(ap::tool::SelfPath()).parent_path() / "avatarposer-train").string();
  if (!std::filesystem::exists(trainer)) {
    std::cerr << "avatarposer " << command << ": " << kNotBuilt << "\n";
    return 1;
  }
  std::vector<char*> argv{const_cast<char*>(trainer.c_str())};
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  ::execv(trainer.c_str(), argv.data());
  std::cerr << "avatarposer " << command << ": cannot run " << trainer << ": "
            << std::strerror(errno) << "\n";
  return 1;
}
#endif

ap::tool::Registration train_reg(
    "train", "Train the AvatarPoser network from a JSON config", [](CLI::App& app) {
      auto config = std::make_shared<std::string>();
      auto sets = std::make_shared<std::vector<std::string>>();
      auto nproc = std::make_shared<int>(1);
      app.add_option("--config", *config, "training config (configs/avatarposer-paper.json)")
          ->required();
      app.add_option("--set", *sets, "override a config value: section.key=value (repeatable)");
      app.add_option("--nproc", *nproc,
                     "data-parallel processes on this machine (torchrun's environment; "
                     "run.threads is per process, by default the cores / N, and train.batch "
                     "that of all together)")
          ->check(CLI::Range(1, 64));
      return [config, sets, nproc]() -> int {
#ifdef AP_HAVE_TORCH
        if (*nproc > 1) {
          if (std::getenv("RANK") != nullptr)
            throw ap::Error(
                "--nproc: this process is already a rank (RANK is set): launch "
                "either with torchrun's variables or with --nproc, not both");
          // Checked once here, so that a bad config fails before any rank starts.
          ap::TrainConfig::FromFile(*config, *sets).Validate();
          std::vector<std::string> args = {ap::tool::SelfPath(), "train", "--config", *config};
          for (const std::string& s : *sets) args.insert(args.end(), {"--set", s});
          // The ranks share this machine's cores unless the config or a --set says otherwise.
          if (!ap::TrainConfig::Gives(*config, *sets, "run.threads"))
            args.insert(args.end(),
                        {"--set", "run.threads=" + std::to_string(ap::DefaultRankThreads(*nproc))});
          return ap::RunLocalRanks(args, *nproc);
        }
        ap::TuneMallocForTraining();
        const ap::TrainConfig cfg = ap::TrainConfig::FromFile(*config, *sets);
        std::unique_ptr<ap::WindowSource> train, val;
        ap::OpenWindowSources(cfg, &train, &val);
        ap::TrainSummary s;
        ap::RunTraining(cfg, *train, val.get(), &s);
        if (s.rank != 0) return 0;  // rank 0 reports for the run
        std::cout << "trained iterations " << s.start_iteration << " -> " << s.iterations << ", "
                  << s.ms_per_step << " ms/step, " << s.windows_per_s << " windows/s, loss "
                  << s.first_loss << " -> " << s.last_loss;
        if (s.val_mpjpe_cm >= 0)
          std::cout << ", val MPJPE " << s.val_mpjpe_cm << " cm, MPJRE " << s.val_mpjre_deg
                    << " deg";
        if (s.world_size > 1)
          std::cout << ", world size " << s.world_size << ", all-reduce wait "
                    << s.allreduce_wait_ms_per_step << " ms/step";
        if (s.peak_rss_mb >= 0)
          std::cout << ", rank 0 peak RSS " << static_cast<long>(s.peak_rss_mb) << " MB, PSS "
                    << static_cast<long>(s.pss_mb) << " MB";
        std::cout << "\nmodel: " << cfg.run.out_dir << "/model.safetensors\n";
        return 0;
#else
        std::vector<std::string> args = {"train", "--config", *config, "--nproc",
                                         std::to_string(*nproc)};
        for (const std::string& s : *sets) args.insert(args.end(), {"--set", s});
        return HandOver("train", args);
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
        std::vector<std::string> args = {"export", "--checkpoint", *dir, "--out", *out};
        if (*fp16) args.push_back("--fp16");
        return HandOver("export", args);
#endif
      };
    });

}  // namespace
