// The AvatarPoser trainer's public, torch-free interface: the training configuration (JSON, see
// docs/training.md), the dataset-loader hook the data engine registers, training and export.
// Everything that touches libtorch lives in the .cc files of src/offline/train/.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "offline/window_source.h"
#include "runtime/model_arch.h"

namespace ap {

// The architecture (runtime/model_arch.h, shared with the runtime) and what only training uses.
struct ModelConfig : ModelArch {
  double dropout = 0.1;
  // Paper variant: run the last encoder layer's query, attention and feed-forward on the last
  // frame only (the same result, much cheaper).
  bool last_frame_fast_path = true;
};

struct LossConfig {
  double w_ori = 0.05;  // paper; the official code uses 0.02
  double w_rot = 1.0;
  double w_fk = 1.0;
  double w_trans = 1.0;  // predict_translation: L1 of the pelvis position relative to the head (m)
  double w_kl = 1e-3;    // vae: KL divergence of the posterior from N(0, I)
  // Models that predict every frame: L1 of the frame-to-frame change of the FK positions
  // against the ground truth's (metres per frame); 0: off.
  double w_vel = 0.0;
  // model.foot_contacts: the contact logits' binary cross-entropy, and the sliding of feet that
  // stand in the ground truth (AvatarPoserLoss; every-frame models only).
  double w_contact = 0.1;
  double w_slide = 0.0;
};

struct OptimConfig {
  int batch = 256;  // windows per step, of all data-parallel ranks together
  int iterations = 100000;
  double lr = 1e-4;
  int lr_step = 20000;  // lr *= lr_gamma every lr_step iterations ...
  double lr_gamma = 0.5;
  std::vector<int> lr_milestones;  // ... or at these iterations when not empty (official code)
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8, weight_decay = 0.0;
  // Weight averaging (SWA, Izmailov et al. 2018): from this iteration on, the exported and
  // validated model is the running mean of the weights after every step; -1: off.
  int average_from = -1;
  // Start from these weights (a safetensors file of the same architecture, as `export` writes)
  // instead of a random initialisation, e.g. to fine-tune a model on re-prepared data; "": off.
  // A resumed run ignores it (the checkpoint holds the weights).
  std::string init_from;
  // Train only the parameters whose names start with one of these (e.g. "foot_contact_decoder."
  // to teach a trained network's new head without changing its pose); empty: all of them.
  std::vector<std::string> trainable;
};

struct RunConfig {
  int seed = 1;
  int threads = 2;              // torch::set_num_threads, per process
  std::string device = "auto";  // "auto" | "cpu" | "cuda"
  std::string out_dir = "runs/avatarposer";
  int val_every = 1000;
  int val_windows = 1024;
  int checkpoint_every = 5000;
  int log_every = 100;
  bool resume = true;     // continue from out_dir/checkpoint when it exists
  bool progress = true;   // the one-line progress bar on stderr
  bool fast_gemm = true;  // use oneDNN's sgemm (bundled with libtorch) on the CPU
  // Data-parallel runs: a collective that waits longer than this for another rank (dead, hung
  // or stopped) ends the run with an error.
  double timeout_s = 300;
};

struct DataConfig {
  std::string train, val;  // dataset paths, opened by the registered loader
  int split_seed = 0;
  bool augment = false;
  double twist_deg = 0;       // with augment: leaf-tracker twist range, degrees (SamplerOptions)
  double twist_rate_dps = 0;  // with augment: its rate range over a window, degrees per second
  bool mirror = false;        // with augment: half of the windows mirrored (left <-> right)
  // With augment (SamplerOptions, offline/augment.h): playback speed range; body stature range,
  // metres (0: SMPL's size), and the arms' and legs' factor range 1 +- limb_ratio; the devices'
  // held offsets (cm, deg), per-frame noise (standard deviations, cm, deg) and dropouts
  // (probability per tracker and window, up to dropout_frames frames held).
  double speed_min = 1, speed_max = 1;
  double stature_min_m = 0, stature_max_m = 0, limb_ratio = 0;
  double offset_cm = 0, offset_deg = 0, noise_cm = 0, noise_deg = 0;
  double dropout = 0;
  int dropout_frames = 0;
  bool synthetic = false;  // train on SyntheticWindowSource instead (tests, smoke runs)
  int synthetic_sequences = 64;
  int synthetic_frames = 600;
  bool synthetic_pelvis = false;  // add the pelvis tracker (72 features)
};

struct TrainConfig {
  ModelConfig model;
  LossConfig loss;
  OptimConfig train;
  RunConfig run;
  DataConfig data;

  // The full configuration as JSON (every key, with its value).
  std::string ToJson() const;
  // Starts from the defaults, applies a JSON object (unknown keys are errors), then
  // `sets` of the form "section.key=value" (value parsed as JSON, else taken as a string).
  static TrainConfig FromJson(const std::string& json, const std::vector<std::string>& sets = {},
                              const std::string& origin = "config");
  static TrainConfig FromFile(const std::string& path, const std::vector<std::string>& sets = {});
  // Whether the config file at `path` or one of `sets` gives "section.key" a value (else it
  // keeps its default): `train --nproc` sets run.threads only where neither does.
  static bool Gives(const std::string& path, const std::vector<std::string>& sets,
                    const std::string& key);
  // Throws ap::Error when a value is out of range.
  void Validate() const;
};

// Dataset hook: the data engine registers a loader of prepared datasets: `path` with the split
// and augmentation of `data` (augment false: none, as for validation).
using WindowSourceFactory = std::function<std::unique_ptr<WindowSource>(
    const std::string& path, const DataConfig& data, bool augment)>;
void SetDatasetLoader(WindowSourceFactory factory);
bool HasDatasetLoader();
// Opens data.train (augment as configured) and data.val (no augmentation; null when data.val
// is empty), or synthetic sources when data.synthetic is set.
void OpenWindowSources(const TrainConfig& cfg, std::unique_ptr<WindowSource>* train,
                       std::unique_ptr<WindowSource>* val);

struct TrainSummary {
  int start_iteration = 0, iterations = 0;
  double first_loss = 0, last_loss = 0;          // mean loss of the first / last logged interval
  double val_mpjpe_cm = -1, val_mpjre_deg = -1;  // last validation (-1: none)
  double ms_per_step = 0, windows_per_s = 0;     // windows of all ranks together
  long long parameters = 0;
  int world_size = 1, rank = 0;
  double allreduce_wait_ms_per_step = 0;  // data-parallel: time blocked on the gradient sum
  // This process at the end (Linux; -1 elsewhere): its peak resident set (VmHWM), and its
  // proportional set (Pss: pages shared with N processes, as the mapped dataset, count 1/N).
  double peak_rss_mb = -1, pss_mb = -1;
};

// Raises glibc malloc's mmap and trim thresholds (large tensors are reused instead of mapped
// and unmapped every step; same effect as GLIBC_TUNABLES).
void TuneMallocForTraining();

// Trains to cfg.train.iterations, resuming from cfg.run.out_dir/checkpoint when asked. Writes
// out_dir/log.csv, checkpoints to out_dir/checkpoint and exports out_dir/model.safetensors.
// Data-parallel when torchrun's environment names several ranks (RANK, WORLD_SIZE, MASTER_ADDR,
// MASTER_PORT; offline/train/distributed.h): each rank trains on its slice of every batch, the
// gradients are averaged by c10d, and rank 0 alone writes. Returns 0; throws ap::Error on bad
// configuration or data, or when another rank fails.
int RunTraining(const TrainConfig& cfg, WindowSource& train, WindowSource* val,
                TrainSummary* summary = nullptr);

// Exports the model of a checkpoint folder to safetensors (F16 when asked).
void ExportCheckpoint(const std::string& checkpoint_dir, const std::string& out_path, bool fp16);

// Number of parameters of the network a configuration describes.
long long CountParameters(const ModelConfig& cfg);

}  // namespace ap
