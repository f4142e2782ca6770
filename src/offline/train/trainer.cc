// The training loop: Adam with a step schedule, validation (MPJPE / MPJRE), checkpoints with
// resume, the progress line, the CSV log and the final export; see trainer.h.
#include "offline/train/trainer.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "offline/train/distributed.h"
#include "offline/train/model.h"

namespace ap {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

// Gradient buckets of the data-parallel all-reduce: a few per model, so that the first starts
// while the backward pass is still computing the others.
constexpr std::size_t kBucketBytes = 4u << 20;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

torch::Device ResolveDevice(const std::string& name) {
  if (name == "cpu") return torch::kCPU;
  if (name == "cuda") {
    if (!torch::cuda::is_available())
      throw Error("config: run.device is \"cuda\" but this libtorch sees no CUDA device");
    return torch::kCUDA;
  }
  return torch::cuda::is_available() ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
}

double LearningRate(const OptimConfig& o, long long it) {
  long long drops = 0;
  if (!o.lr_milestones.empty()) {
    for (int m : o.lr_milestones) drops += it >= m;
  } else {
    drops = it / o.lr_step;
  }
  return o.lr * std::pow(o.lr_gamma, static_cast<double>(drops));
}

std::string FormatDuration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long long t = static_cast<long long>(s);
  char buf[64];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%lldh%02lldm", t / 3600, (t / 60) % 60);
  else
    std::snprintf(buf, sizeof buf, "%lldm%02llds", t / 60, t % 60);
  return buf;
}

// A batch of windows as device tensors.
struct Batch {
  torch::Tensor features, targets;  // [B, T, F], [B, T, 132]
  torch::Tensor contacts;           // [B, T, 2] when asked for (foot_contacts), else undefined
};

// Windows first .. first + batch - 1 of the source's stream.
Batch SampleBatch(WindowSource& src, std::uint64_t first, int batch, int window,
                  torch::Device device, bool contacts = false) {
  const int F = src.feature_dim();
  torch::Tensor f = torch::empty({batch, window, F}, torch::kFloat);
  torch::Tensor t = torch::empty({batch, window, 132}, torch::kFloat);
  torch::Tensor c = contacts ? torch::empty({batch, window, 2}, torch::kFloat) : torch::Tensor();
  src.Sample(first, batch, window, f.data_ptr<float>(), t.data_ptr<float>(),
             contacts ? c.data_ptr<float>() : nullptr);
  return {f.to(device), t.to(device), contacts ? c.to(device) : c};
}

struct ValMetrics {
  double mpjpe_cm = 0, mpjre_deg = 0;
  double contact_accuracy = -1;  // foot_contacts: the share of feet whose stand is predicted
};

// pred, target [N, 132] on the CPU: FK on SMPL-22, predicted head placed on the true head.
ValMetrics Metrics(const torch::Tensor& pred, const torch::Tensor& target) {
  const Skeleton& skel = Smpl22();
  const int J = smpl::kNumJoints;
  const int64_t N = pred.size(0);
  torch::Tensor p = pred.to(torch::kDouble).contiguous(),
                t = target.to(torch::kDouble).contiguous();
  const double* pp = p.data_ptr<double>();
  const double* tp = t.data_ptr<double>();
  std::vector<Mat3> lp(J), lt(J);
  std::vector<Vec3> gp(J), gt(J);
  const Vec3 zero = Vec3::Zero();
  double pos_sum = 0, rot_sum = 0;
  for (int64_t n = 0; n < N; ++n) {
    for (int j = 0; j < J; ++j) {
      lp[j] = SixDToMatrix(Vec6(Eigen::Map<const Vec6>(pp + n * 132 + 6 * j)));
      lt[j] = SixDToMatrix(Vec6(Eigen::Map<const Vec6>(tp + n * 132 + 6 * j)));
    }
    ForwardKinematics(skel, lp.data(), &zero, 1, nullptr, gp.data());
    ForwardKinematics(skel, lt.data(), &zero, 1, nullptr, gt.data());
    const Vec3 trans = gt[smpl::kHead] - gp[smpl::kHead];
    for (int j = 0; j < J; ++j) pos_sum += (gp[j] + trans - gt[j]).norm();
    for (int j = 1; j < J; ++j) {
      const Vec3 d = MatrixToAxisAngle(lt[j]) - MatrixToAxisAngle(lp[j]);
      for (int a = 0; a < 3; ++a) rot_sum += std::abs(std::remainder(d[a], 2 * kPi));
    }
  }
  ValMetrics m;
  m.mpjpe_cm = 100.0 * pos_sum / double(N * J);
  m.mpjre_deg = Rad2Deg(rot_sum / double(N * (J - 1) * 3));
  return m;
}

class Validator {
 public:
  Validator(WindowSource& val, int windows, int window, torch::Device device, const ModelArch& arch)
      : arch_(arch), data_(SampleBatch(val, 0, windows, window, device, arch.foot_contacts)) {}
  ValMetrics Run(AvatarPoserNet& model) {
    model->eval();
    std::vector<torch::Tensor> preds;
    {
      torch::InferenceMode guard;
      const int64_t V = data_.features.size(0);
      for (int64_t s = 0; s < V; s += 256)
        preds.push_back(
            model->ForwardLast(data_.features.narrow(0, s, std::min<int64_t>(256, V - s))));
    }
    model->train();
    torch::Tensor out = torch::cat(preds, 0).to(torch::kCPU);
    torch::Tensor target = data_.targets.select(1, data_.targets.size(1) - 1).to(torch::kCPU);
    ValMetrics m = Metrics(out.narrow(1, 0, 132), target);
    if (arch_.foot_contacts) {
      torch::Tensor stands = out.narrow(1, arch_.foot_contact_column(), 2) > 0;
      torch::Tensor truth = data_.contacts.select(1, data_.contacts.size(1) - 1).to(torch::kCPU);
      m.contact_accuracy = (stands == (truth > 0.5)).to(torch::kDouble).mean().item<double>();
    }
    return m;
  }

 private:
  ModelArch arch_;
  Batch data_;
};

// The running mean of a model's weights after each step (OptimConfig::average_from).
class WeightAverage {
 public:
  WeightAverage(const ModelConfig& cfg, torch::Device device) : model_(cfg) {
    model_->to(device);
    model_->eval();
  }
  void Add(AvatarPoserNet& m) {
    torch::NoGradGuard no_grad;
    const std::vector<torch::Tensor> dst = model_->parameters(), src = m->parameters();
    ++count_;
    for (std::size_t i = 0; i < dst.size(); ++i) {
      if (count_ == 1)
        dst[i].copy_(src[i]);
      else
        dst[i].lerp_(src[i], 1.0 / static_cast<double>(count_));  // mean += (x - mean) / n
    }
  }
  long long count() const { return count_; }
  AvatarPoserNet& model() { return model_; }
  void Save(const fs::path& path) { torch::save(model_, path.string()); }
  void Load(const fs::path& path, long long count, torch::Device device) {
    torch::load(model_, path.string(), device);
    model_->eval();
    count_ = count;
  }

 private:
  AvatarPoserNet model_;
  long long count_ = 0;
};

struct CheckpointState {
  long long iteration = 0;
  double wall_s = 0;
  long long averaged = 0;  // steps in the weight average (average.pt)
  int world = 1;           // the world size that wrote it (for the record: any may resume)
};

// Writes a new folder beside `dir`, then swaps it in: an interrupted write leaves the last
// checkpoint (as `dir`, or as dir.old between the two renames) loadable. The training windows
// need no state: the iteration names them (WindowSource::Sample).
void SaveCheckpoint(const fs::path& dir, const TrainConfig& cfg, AvatarPoserNet& model,
                    torch::optim::Adam& opt, CheckpointState st, WeightAverage* average) {
  const fs::path tmp = dir.string() + ".tmp", old = dir.string() + ".old";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  WriteFileAtomic((tmp / "config.json").string(), cfg.ToJson());
  torch::save(model, (tmp / "model.pt").string());
  torch::save(opt, (tmp / "optimizer.pt").string());
  {
    auto gen = at::detail::getDefaultCPUGenerator();
    torch::Tensor rng;
    {
      std::lock_guard<std::mutex> lock(gen.mutex());
      rng = gen.get_state();
    }
    torch::save(rng, (tmp / "rng.pt").string());
  }
  st.averaged = average ? average->count() : 0;
  if (st.averaged > 0) average->Save(tmp / "average.pt");
  nlohmann::json j = {{"iteration", st.iteration},
                      {"wall_s", st.wall_s},
                      {"averaged", st.averaged},
                      {"world_size", st.world}};
  WriteFileAtomic((tmp / "state.json").string(), j.dump(2));
  fs::remove_all(old);
  if (fs::exists(dir)) fs::rename(dir, old);
  fs::rename(tmp, dir);
  fs::remove_all(old);
}

bool SameModel(const ModelConfig& a, const ModelConfig& b) {
  TrainConfig x, y;
  x.model = a;
  y.model = b;
  x.model.last_frame_fast_path = y.model.last_frame_fast_path;  // same weights either way
  return x.ToJson() == y.ToJson();
}

CheckpointState LoadCheckpoint(const fs::path& dir, const TrainConfig& cfg, AvatarPoserNet& model,
                               torch::optim::Adam& opt, torch::Device device,
                               WeightAverage* average) {
  const TrainConfig old = TrainConfig::FromFile((dir / "config.json").string());
  if (!SameModel(old.model, cfg.model))
    throw Error(dir.string() +
                ": the checkpoint's model section differs from the config; use "
                "another run.out_dir or run.resume=false");
  torch::load(model, (dir / "model.pt").string(), device);
  torch::load(opt, (dir / "optimizer.pt").string(), device);
  torch::Tensor rng;
  torch::load(rng, (dir / "rng.pt").string());
  {
    auto gen = at::detail::getDefaultCPUGenerator();
    std::lock_guard<std::mutex> lock(gen.mutex());
    gen.set_state(rng);
  }
  nlohmann::json j = nlohmann::json::parse(ReadFile((dir / "state.json").string()), nullptr, false);
  if (j.is_discarded() || !j.contains("iteration"))
    throw Error((dir / "state.json").string() + ": not a trainer state file");
  CheckpointState st;
  st.iteration = j["iteration"].get<long long>();
  st.wall_s = j.value("wall_s", 0.0);
  st.averaged = j.value("averaged", 0LL);
  if (average && st.averaged > 0) {
    if (!fs::exists(dir / "average.pt"))
      throw Error(dir.string() + ": state.json counts a weight average but average.pt is missing");
    average->Load(dir / "average.pt", st.averaged, device);
  }
  return st;
}

class Progress {
 public:
  Progress(bool on, long long total) : on_(on), total_(total), tty_(isatty(2) != 0) {}
  void Update(long long it, double loss, double its, double wps, bool force) {
    if (!on_) return;
    const auto now = Clock::now();
    if (!force && Seconds(last_, now) < (tty_ ? 0.5 : 30.0)) return;
    last_ = now;
    const double eta = its > 0 ? double(total_ - it) / its : -1;
    char buf[256], loss_text[32] = "-";
    if (std::isfinite(loss)) std::snprintf(loss_text, sizeof loss_text, "%.5f", loss);
    std::snprintf(buf, sizeof buf, "it %lld/%lld  loss %s  %.2f it/s  %.0f windows/s  ETA %s", it,
                  total_, loss_text, its, wps, FormatDuration(eta).c_str());
    if (tty_)
      std::cerr << "\r\033[K" << buf << std::flush;
    else
      std::cerr << buf << "\n";
  }
  void Done() {
    if (on_ && tty_) std::cerr << "\n";
  }

 private:
  bool on_;
  long long total_;
  bool tty_;
  Clock::time_point last_ = Clock::now() - std::chrono::hours(1);
};

// A "Key:   123 kB" line's value of a /proc file, in MB; -1 when absent.
double ProcKilobytes(const char* file, const char* key) {
  std::ifstream in(file);
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line))
    if (line.rfind(k, 0) == 0) return std::atof(line.c_str() + k.size()) / 1024.0;
  return -1;
}

// The checkpoint to resume from: `dir`, or dir.old when a save was cut between its renames.
fs::path ResumableCheckpoint(const fs::path& dir) {
  if (fs::exists(dir / "state.json")) return dir;
  const fs::path old = dir.string() + ".old";
  if (fs::exists(old / "state.json")) return old;
  return {};
}

}  // namespace

int RunTraining(const TrainConfig& cfg, WindowSource& train, WindowSource* val,
                TrainSummary* summary) {
  cfg.Validate();
  TuneMallocForTraining();
  torch::set_num_threads(cfg.run.threads);
  SetFastGemm(cfg.run.fast_gemm);
  if (train.feature_dim() != cfg.model.input_dim)
    throw Error("config: model.input_dim is " + std::to_string(cfg.model.input_dim) +
                " but the training data has " + std::to_string(train.feature_dim()) +
                " features per frame");
  if (val && val->feature_dim() != cfg.model.input_dim)
    throw Error("config: the validation data has " + std::to_string(val->feature_dim()) +
                " features per frame, the model expects " + std::to_string(cfg.model.input_dim));
  const RankEnv env = RankEnvFromEnvironment();
  const int B = cfg.train.batch, T = cfg.model.window, W = env.world;
  if (B % W != 0)
    throw Error("config: train.batch " + std::to_string(B) + " (the batch of all ranks together) " +
                "is not divisible by the world size " + std::to_string(W));
  const int local_batch = B / W;
  const bool lead = env.rank == 0;  // writes the log, checkpoints and the model
  torch::Device device = ResolveDevice(cfg.run.device);
  if (device.is_cuda() && W > 1)  // one GPU per rank of a node, as torchrun's LOCAL_RANK says
    device = torch::Device(
        torch::kCUDA, static_cast<c10::DeviceIndex>(env.local_rank % torch::cuda::device_count()));
  std::unique_ptr<DataParallel> dp;
  if (W > 1) dp = std::make_unique<DataParallel>(env, device, cfg.run.timeout_s);
  // Built before seeding, so that its initialisation draws nothing from the training's stream.
  std::unique_ptr<WeightAverage> average;
  if (cfg.train.average_from >= 0) average = std::make_unique<WeightAverage>(cfg.model, device);
  torch::manual_seed(static_cast<uint64_t>(cfg.run.seed));
  if (device.is_cuda()) torch::cuda::manual_seed_all(static_cast<uint64_t>(cfg.run.seed));

  AvatarPoserNet model(cfg.model);
  model->to(device);
  model->train();
  torch::optim::Adam opt(model->parameters(), torch::optim::AdamOptions(cfg.train.lr)
                                                  .betas({cfg.train.beta1, cfg.train.beta2})
                                                  .eps(cfg.train.eps)
                                                  .weight_decay(cfg.train.weight_decay));
  const TorchFk fk(device);
  const fs::path out(cfg.run.out_dir);
  fs::create_directories(out);
  const fs::path ckpt = out / "checkpoint";

  CheckpointState st;
  const fs::path resume_from = cfg.run.resume ? ResumableCheckpoint(ckpt) : fs::path();
  if (!resume_from.empty()) {
    st = LoadCheckpoint(resume_from, cfg, model, opt, device, average.get());
  } else if (!cfg.train.init_from.empty()) {
    try {
      LoadSafetensors(model, cfg.train.init_from);
    } catch (const std::exception& e) {
      throw Error("train.init_from: " + std::string(e.what()));
    }
  }
  if (!cfg.train.trainable.empty()) {
    int trained = 0;
    for (auto& item : model->named_parameters()) {
      bool on = false;
      for (const std::string& prefix : cfg.train.trainable) on |= item.key().rfind(prefix, 0) == 0;
      item.value().set_requires_grad(on);
      trained += on;
    }
    if (trained == 0) throw Error("config: train.trainable names no parameter of the model");
  }
  if (dp) {
    // Every rank resumes at the same step and starts from rank 0's weights; their dropout masks
    // differ (each rank its own generator, drawn from the seed, its rank and the step).
    dp->CheckSame(st.iteration, "the iteration resumed from");
    dp->CheckSame(st.averaged, "the number of steps in the weight average");
    dp->Broadcast(model->parameters());
    if (average && st.averaged > 0) dp->Broadcast(average->model()->parameters());
    if (!lead)
      torch::manual_seed(WindowSeed(static_cast<std::uint64_t>(cfg.run.seed) + env.rank,
                                    static_cast<std::uint64_t>(st.iteration)));
    dp->Attach(model->parameters(), kBucketBytes);
  }
  // The model that is validated and exported: the weight average once it has begun.
  const auto result = [&]() -> AvatarPoserNet& {
    return average && average->count() > 0 ? average->model() : model;
  };
  const long long start = st.iteration, total = cfg.train.iterations;
  const long long params = model->ParameterCount();
  if (cfg.run.progress && lead) {
    std::cerr << "avatarposer train: " << VariantName(cfg.model.variant) << " model, " << params
              << " parameters, device " << (device.is_cuda() ? "cuda" : "cpu") << ", "
              << cfg.run.threads << " threads, fast gemm "
              << (cfg.run.fast_gemm && FastGemmAvailable() ? "on" : "off") << ", iterations "
              << start << " -> " << total;
    if (dp)
      std::cerr << ", world size " << W << " (" << dp->backend() << "), " << local_batch
                << " windows per rank";
    std::cerr << "\n";
  }

  std::unique_ptr<Validator> validator;
  if (val && lead)
    validator =
        std::make_unique<Validator>(*val, cfg.run.val_windows, cfg.model.window, device, cfg.model);

  const fs::path log_path = out / "log.csv";
  std::ofstream log;
  if (lead) {
    const bool new_log = start == 0 || !fs::exists(log_path);
    log.open(log_path, new_log ? std::ios::trunc : std::ios::app);
    if (!log) throw Error(log_path.string() + ": cannot write the training log");
    if (new_log)
      log << "iteration,wall_s,loss,loss_ori,loss_rot,loss_fk,lr,val_mpjpe_cm,val_mpjre_deg,"
             "world_size,loss_contact,loss_slide,val_contact_accuracy\n";
  }

  TrainSummary sum;
  sum.start_iteration = static_cast<int>(start);
  sum.parameters = params;
  sum.world_size = W;
  sum.rank = env.rank;
  Progress progress(cfg.run.progress && lead, total);
  const auto t_run = Clock::now();
  double step_s = 0;
  long long steps = 0, interval_n = 0;
  torch::Tensor acc = torch::zeros({6}, torch::TensorOptions().device(device));
  bool first_logged = false;
  double last_loss = NAN;

  for (long long it = start; it < total; ++it) {
    const auto t0 = Clock::now();
    const double lr = LearningRate(cfg.train, it);
    for (auto& group : opt.param_groups())
      static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
    // This rank's slice of the iteration's B windows.
    const std::uint64_t first = static_cast<std::uint64_t>(it) * static_cast<std::uint64_t>(B) +
                                static_cast<std::uint64_t>(env.rank) * local_batch;
    Batch batch = SampleBatch(train, first, local_batch, T, device, cfg.model.foot_contacts);
    AvatarPoserNetImpl::TrainOutput fwd = model->ForwardTrain(batch.features, batch.targets);
    torch::Tensor pred = fwd.pred, target = batch.targets, contacts = batch.contacts;
    if (cfg.model.all_frames()) {
      pred = pred.reshape({-1, cfg.model.output_dim()});
      target = target.reshape({-1, 132});
      if (contacts.defined()) contacts = contacts.reshape({-1, 2});
    } else {
      target = target.select(1, T - 1);
      if (contacts.defined()) contacts = contacts.select(1, T - 1);
    }
    LossParts loss = AvatarPoserLoss(pred, target, cfg.loss, fk, cfg.model,
                                     cfg.model.all_frames() ? T : 1, contacts);
    if (fwd.kl.defined()) loss.total = loss.total + cfg.loss.w_kl * fwd.kl;
    opt.zero_grad();
    loss.total.backward();
    if (dp) dp->FinishGradients();  // the mean over the ranks: the gradient of all B windows
    opt.step();
    if (average && it + 1 > cfg.train.average_from) average->Add(model);
    const torch::Tensor none = torch::zeros({}, loss.total.options());
    acc += torch::stack({loss.total, loss.ori, loss.rot, loss.fk,
                         loss.contact.defined() ? loss.contact : none,
                         loss.slide.defined() ? loss.slide : none})
               .detach();
    ++interval_n;
    ++steps;
    step_s += Seconds(t0, Clock::now());

    const long long done = it + 1;
    // The same on every rank (a data-parallel log step averages the ranks' losses).
    const bool val_step = val && (done % cfg.run.val_every == 0 || done == total);
    const bool do_log = val_step || done % cfg.run.log_every == 0 || done == total;
    const double its = double(steps) / std::max(step_s, 1e-9);
    if (do_log) {
      torch::Tensor a = (acc / double(interval_n)).to(torch::kCPU);
      if (dp) dp->Mean(&a);
      const float* m = a.data_ptr<float>();
      last_loss = m[0];
      if (!first_logged) {
        sum.first_loss = m[0];
        first_logged = true;
      }
      sum.last_loss = m[0];
      const auto text = [](const char* format, double v) {
        char b[32];
        std::snprintf(b, sizeof b, format, v);
        return std::string(b);
      };
      std::string vp, vr, vc;
      if (validator && val_step) {
        const ValMetrics vm = validator->Run(result());
        sum.val_mpjpe_cm = vm.mpjpe_cm;
        sum.val_mpjre_deg = vm.mpjre_deg;
        vp = text("%.4f", vm.mpjpe_cm);
        vr = text("%.4f", vm.mpjre_deg);
        if (vm.contact_accuracy >= 0) vc = text("%.4f", vm.contact_accuracy);
      }
      if (lead) {
        const double wall = st.wall_s + Seconds(t_run, Clock::now());
        char row[256];
        std::snprintf(row, sizeof row, "%lld,%.3f,%.6f,%.6f,%.6f,%.6f,%.3g,", done, wall, m[0],
                      m[1], m[2], m[3], lr);
        const bool with_contacts = cfg.model.foot_contacts;
        const bool slide = with_contacts && cfg.loss.w_slide > 0;
        log << row << vp << "," << vr << "," << W << ","
            << (with_contacts ? text("%.6f", m[4]) : "") << "," << (slide ? text("%.6f", m[5]) : "")
            << "," << vc << "\n"
            << std::flush;
      }
      acc.zero_();
      interval_n = 0;
    }
    if (lead && (done % cfg.run.checkpoint_every == 0 || done == total)) {
      CheckpointState now{done, st.wall_s + Seconds(t_run, Clock::now()), 0, W};
      SaveCheckpoint(ckpt, cfg, model, opt, now, average.get());
    }
    progress.Update(done, last_loss, its, its * B, done == total);
  }
  progress.Done();
  sum.iterations = static_cast<int>(total);
  if (steps > 0) {
    sum.ms_per_step = 1000.0 * step_s / double(steps);
    sum.windows_per_s = double(steps) * B / step_s;
    if (dp) sum.allreduce_wait_ms_per_step = 1000.0 * dp->wait_seconds() / double(steps);
  }
  if (lead) {
    if (start == total && resume_from.empty())
      SaveCheckpoint(ckpt, cfg, model, opt, {total, st.wall_s, 0, W}, average.get());
    // A checkpoint past the target (a later stage's) is exported as it is, with its iteration.
    ExportSafetensors(result(), cfg, std::max(start, total), (out / "model.safetensors").string(),
                      false);
  }
  sum.peak_rss_mb = ProcKilobytes("/proc/self/status", "VmHWM");
  sum.pss_mb = ProcKilobytes("/proc/self/smaps_rollup", "Pss");
  if (summary) *summary = sum;
  return 0;
}

void ExportCheckpoint(const std::string& checkpoint_dir, const std::string& out_path, bool fp16) {
  const fs::path dir(checkpoint_dir);
  if (!fs::exists(dir / "model.pt") || !fs::exists(dir / "config.json"))
    throw Error(checkpoint_dir + ": not a checkpoint folder (needs config.json and model.pt)");
  const TrainConfig cfg = TrainConfig::FromFile((dir / "config.json").string());
  long long iteration = 0, averaged = 0;
  if (fs::exists(dir / "state.json")) {
    nlohmann::json j =
        nlohmann::json::parse(ReadFile((dir / "state.json").string()), nullptr, false);
    if (!j.is_discarded()) {
      iteration = j.value("iteration", 0LL);
      averaged = j.value("averaged", 0LL);
    }
  }
  // The weight average when the checkpoint has one (OptimConfig::average_from), as training
  // exports it.
  const fs::path weights = averaged > 0 ? dir / "average.pt" : dir / "model.pt";
  if (!fs::exists(weights))
    throw Error(checkpoint_dir + ": state.json counts a weight average but average.pt is missing");
  AvatarPoserNet model(cfg.model);
  torch::load(model, weights.string());
  ExportSafetensors(model, cfg, iteration, out_path, fp16);
}

}  // namespace ap
