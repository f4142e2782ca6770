// TrainConfig <-> JSON, --set overrides, the dataset-loader registry, window-source opening and
// malloc tuning: the torch-free part of the trainer (trainer.h).
#include <malloc.h>

#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <type_traits>

#include "core/atomic_file.h"
#include "core/error.h"
#include "offline/dataset.h"
#include "offline/train/synthetic_source.h"
#include "offline/train/trainer.h"

namespace ap {

using nlohmann::json;

namespace {

json ToJsonObject(const TrainConfig& c) {
  json j;
  j["model"] = ModelArchToJson(c.model);
  j["model"]["dropout"] = c.model.dropout;
  j["model"]["last_frame_fast_path"] = c.model.last_frame_fast_path;
  j["loss"] = {{"w_ori", c.loss.w_ori},         {"w_rot", c.loss.w_rot},    {"w_fk", c.loss.w_fk},
               {"w_trans", c.loss.w_trans},     {"w_kl", c.loss.w_kl},      {"w_vel", c.loss.w_vel},
               {"w_contact", c.loss.w_contact}, {"w_slide", c.loss.w_slide}};
  j["train"] = {{"batch", c.train.batch},
                {"iterations", c.train.iterations},
                {"lr", c.train.lr},
                {"lr_step", c.train.lr_step},
                {"lr_gamma", c.train.lr_gamma},
                {"lr_milestones", c.train.lr_milestones},
                {"adam_beta1", c.train.beta1},
                {"adam_beta2", c.train.beta2},
                {"adam_eps", c.train.eps},
                {"weight_decay", c.train.weight_decay},
                {"average_from", c.train.average_from},
                {"init_from", c.train.init_from},
                {"trainable", c.train.trainable}};
  j["run"] = {{"seed", c.run.seed},
              {"threads", c.run.threads},
              {"device", c.run.device},
              {"out_dir", c.run.out_dir},
              {"val_every", c.run.val_every},
              {"val_windows", c.run.val_windows},
              {"checkpoint_every", c.run.checkpoint_every},
              {"log_every", c.run.log_every},
              {"resume", c.run.resume},
              {"progress", c.run.progress},
              {"fast_gemm", c.run.fast_gemm},
              {"timeout_s", c.run.timeout_s}};
  j["data"] = {{"train", c.data.train},
               {"val", c.data.val},
               {"split_seed", c.data.split_seed},
               {"augment", c.data.augment},
               {"twist_deg", c.data.twist_deg},
               {"twist_rate_dps", c.data.twist_rate_dps},
               {"mirror", c.data.mirror},
               {"speed_min", c.data.speed_min},
               {"speed_max", c.data.speed_max},
               {"stature_min_m", c.data.stature_min_m},
               {"stature_max_m", c.data.stature_max_m},
               {"limb_ratio", c.data.limb_ratio},
               {"offset_cm", c.data.offset_cm},
               {"offset_deg", c.data.offset_deg},
               {"noise_cm", c.data.noise_cm},
               {"noise_deg", c.data.noise_deg},
               {"dropout", c.data.dropout},
               {"dropout_frames", c.data.dropout_frames},
               {"synthetic", c.data.synthetic},
               {"synthetic_sequences", c.data.synthetic_sequences},
               {"synthetic_frames", c.data.synthetic_frames},
               {"synthetic_pelvis", c.data.synthetic_pelvis}};
  return j;
}

template <typename T>
void Get(const json& j, const char* section, const char* key, T* out) {
  const json& v = j.at(section).at(key);
  if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    // Range-checked: get<int>() would wrap 2^32 + 3 to 3.
    const bool fits =
        v.is_number_unsigned()
            ? v.get<std::uint64_t>() <= static_cast<std::uint64_t>(std::numeric_limits<T>::max())
            : v.get<std::int64_t>() >= static_cast<std::int64_t>(std::numeric_limits<T>::min()) &&
                  (v.get<std::int64_t>() < 0 ||
                   static_cast<std::uint64_t>(v.get<std::int64_t>()) <=
                       static_cast<std::uint64_t>(std::numeric_limits<T>::max()));
    if (!fits)
      throw Error(std::string("config: ") + section + "." + key + " = " + v.dump() +
                  " is out of range");
  }
  *out = v.get<T>();
}

TrainConfig FromJsonObject(const json& j) {
  TrainConfig c;
  ModelArch& arch = c.model;
  arch = ModelArchFromJson(j.at("model"), "config: model.");
  Get(j, "model", "dropout", &c.model.dropout);
  Get(j, "model", "last_frame_fast_path", &c.model.last_frame_fast_path);
  Get(j, "loss", "w_ori", &c.loss.w_ori);
  Get(j, "loss", "w_rot", &c.loss.w_rot);
  Get(j, "loss", "w_fk", &c.loss.w_fk);
  Get(j, "loss", "w_trans", &c.loss.w_trans);
  Get(j, "loss", "w_kl", &c.loss.w_kl);
  Get(j, "loss", "w_vel", &c.loss.w_vel);
  Get(j, "loss", "w_contact", &c.loss.w_contact);
  Get(j, "loss", "w_slide", &c.loss.w_slide);
  Get(j, "train", "batch", &c.train.batch);
  Get(j, "train", "iterations", &c.train.iterations);
  Get(j, "train", "lr", &c.train.lr);
  Get(j, "train", "lr_step", &c.train.lr_step);
  Get(j, "train", "lr_gamma", &c.train.lr_gamma);
  Get(j, "train", "lr_milestones", &c.train.lr_milestones);
  Get(j, "train", "adam_beta1", &c.train.beta1);
  Get(j, "train", "adam_beta2", &c.train.beta2);
  Get(j, "train", "adam_eps", &c.train.eps);
  Get(j, "train", "weight_decay", &c.train.weight_decay);
  Get(j, "train", "average_from", &c.train.average_from);
  Get(j, "train", "init_from", &c.train.init_from);
  Get(j, "train", "trainable", &c.train.trainable);
  Get(j, "run", "seed", &c.run.seed);
  Get(j, "run", "threads", &c.run.threads);
  Get(j, "run", "device", &c.run.device);
  Get(j, "run", "out_dir", &c.run.out_dir);
  Get(j, "run", "val_every", &c.run.val_every);
  Get(j, "run", "val_windows", &c.run.val_windows);
  Get(j, "run", "checkpoint_every", &c.run.checkpoint_every);
  Get(j, "run", "log_every", &c.run.log_every);
  Get(j, "run", "resume", &c.run.resume);
  Get(j, "run", "progress", &c.run.progress);
  Get(j, "run", "fast_gemm", &c.run.fast_gemm);
  Get(j, "run", "timeout_s", &c.run.timeout_s);
  Get(j, "data", "train", &c.data.train);
  Get(j, "data", "val", &c.data.val);
  Get(j, "data", "split_seed", &c.data.split_seed);
  Get(j, "data", "augment", &c.data.augment);
  Get(j, "data", "twist_deg", &c.data.twist_deg);
  Get(j, "data", "twist_rate_dps", &c.data.twist_rate_dps);
  Get(j, "data", "mirror", &c.data.mirror);
  Get(j, "data", "speed_min", &c.data.speed_min);
  Get(j, "data", "speed_max", &c.data.speed_max);
  Get(j, "data", "stature_min_m", &c.data.stature_min_m);
  Get(j, "data", "stature_max_m", &c.data.stature_max_m);
  Get(j, "data", "limb_ratio", &c.data.limb_ratio);
  Get(j, "data", "offset_cm", &c.data.offset_cm);
  Get(j, "data", "offset_deg", &c.data.offset_deg);
  Get(j, "data", "noise_cm", &c.data.noise_cm);
  Get(j, "data", "noise_deg", &c.data.noise_deg);
  Get(j, "data", "dropout", &c.data.dropout);
  Get(j, "data", "dropout_frames", &c.data.dropout_frames);
  Get(j, "data", "synthetic", &c.data.synthetic);
  Get(j, "data", "synthetic_sequences", &c.data.synthetic_sequences);
  Get(j, "data", "synthetic_frames", &c.data.synthetic_frames);
  Get(j, "data", "synthetic_pelvis", &c.data.synthetic_pelvis);
  return c;
}

// Sets base[path] = value, where the key must exist in the defaults and keep its JSON kind
// (numbers may change between integer and float; integers must stay integers).
void SetKey(json& base, const std::string& path, const json& value, const std::string& origin) {
  json* node = &base;
  std::string part;
  std::istringstream s(path);
  std::vector<std::string> parts;
  while (std::getline(s, part, '.')) parts.push_back(part);
  if (parts.size() != 2) throw Error(origin + ": key '" + path + "' must be section.key");
  for (const std::string& p : parts) {
    if (!node->is_object() || !node->contains(p))
      throw Error(origin + ": unknown key '" + path + "' (see docs/training.md)");
    node = &(*node)[p];
  }
  const bool ok = (node->is_number_integer() && value.is_number_integer()) ||
                  (node->is_number_float() && value.is_number()) ||
                  (node->is_boolean() && value.is_boolean()) ||
                  (node->is_string() && value.is_string()) ||
                  (node->is_array() && value.is_array());
  if (!ok)
    throw Error(origin + ": key '" + path + "' expects a " + node->type_name() + ", got " +
                value.dump(-1, ' ', false, json::error_handler_t::replace));
  *node = value;
}

// Prepared datasets (offline/dataset.h) by default: "PATH", or "PATH#train" / "PATH#val" for
// a split of its sequences (5% to validation, chosen by data.split_seed).
WindowSourceFactory& Loader() {
  static WindowSourceFactory f = [](const std::string& path, const DataConfig& data, bool augment) {
    const auto seed = static_cast<std::uint64_t>(data.split_seed);
    SamplerOptions o;
    o.augment = augment;
    o.max_twist_deg = augment ? data.twist_deg : 0.0;
    o.max_twist_rate_dps = augment ? data.twist_rate_dps : 0.0;
    o.mirror = augment && data.mirror;
    if (augment) {
      o.min_speed = data.speed_min;
      o.max_speed = data.speed_max;
      o.min_stature_m = data.stature_min_m;
      o.max_stature_m = data.stature_max_m;
      o.max_limb_ratio = data.limb_ratio;
      o.device.max_offset_m = data.offset_cm / 100;
      o.device.max_offset_deg = data.offset_deg;
      o.device.noise_m = data.noise_cm / 100;
      o.device.noise_deg = data.noise_deg;
      o.device.dropout = data.dropout;
      o.device.max_dropout_frames = data.dropout_frames;
    }
    o.seed = seed * 7919 + 1;
    return MakeWindowSource(path, kValidationFraction, seed, o);
  };
  return f;
}

}  // namespace

std::string TrainConfig::ToJson() const { return ToJsonObject(*this).dump(2); }

TrainConfig TrainConfig::FromJson(const std::string& text, const std::vector<std::string>& sets,
                                  const std::string& origin) {
  json base = ToJsonObject(TrainConfig());
  json in = json::parse(text, nullptr, false, true);
  if (in.is_discarded()) throw Error(origin + ": not valid JSON");
  if (!in.is_object()) throw Error(origin + ": must be a JSON object");
  for (auto sec = in.begin(); sec != in.end(); ++sec) {
    if (sec.key() == "comment" || sec.key() == "_comment") continue;
    if (!sec.value().is_object())
      throw Error(origin + ": '" + sec.key() + "' must be an object of settings");
    for (auto kv = sec.value().begin(); kv != sec.value().end(); ++kv)
      SetKey(base, sec.key() + "." + kv.key(), kv.value(), origin);
  }
  for (const std::string& set : sets) {
    const auto eq = set.find('=');
    if (eq == std::string::npos) throw Error("--set '" + set + "': expected key=value");
    const std::string key = set.substr(0, eq), text_value = set.substr(eq + 1);
    json v = json::parse(text_value, nullptr, false);
    if (v.is_discarded()) {
      v = text_value;
      try {
        (void)v.dump();  // a raw string must be UTF-8 to be written back (config.json)
      } catch (const json::exception&) {
        throw Error("--set '" + Printable(set) + "': the value is not valid UTF-8");
      }
    }
    SetKey(base, key, v, "--set");
  }
  TrainConfig c = FromJsonObject(base);
  c.Validate();
  return c;
}

TrainConfig TrainConfig::FromFile(const std::string& path, const std::vector<std::string>& sets) {
  return FromJson(ReadFile(path, "config file"), sets, path);
}

bool TrainConfig::Gives(const std::string& path, const std::vector<std::string>& sets,
                        const std::string& key) {
  for (const std::string& set : sets)
    if (set.compare(0, key.size() + 1, key + "=") == 0) return true;
  const json in = json::parse(ReadFile(path, "config file"), nullptr, false, true);
  const std::size_t dot = key.find('.');
  const std::string section = key.substr(0, dot), name = key.substr(dot + 1);
  return in.is_object() && in.contains(section) && in[section].is_object() &&
         in[section].contains(name);
}

void TrainConfig::Validate() const {
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw Error("config: " + what);
  };
  need(model.latent_dim >= 1, "model.latent_dim must be >= 1");
  need(loss.w_trans >= 0 && loss.w_kl >= 0 && loss.w_vel >= 0,
       "loss.w_trans, loss.w_kl and loss.w_vel must be >= 0");
  need(loss.w_contact >= 0 && loss.w_slide >= 0, "loss.w_contact and loss.w_slide must be >= 0");
  need(loss.w_slide == 0 || (model.foot_contacts && model.all_frames()),
       "loss.w_slide needs model.foot_contacts and a model that predicts every frame of the "
       "window (streaming or gru)");
  need(loss.w_vel == 0 || model.all_frames(),
       std::string("loss.w_vel needs a model that predicts every frame of the window (streaming "
                   "or gru), not \"") +
           VariantName(model.variant) + "\"");
  need(model.input_dim > 0 && model.d_model > 0 && model.layers > 0 && model.ff > 0 &&
           model.stabilizer_hidden > 0 && model.decoder_hidden > 0,
       "model sizes must be positive");
  need(model.heads > 0 && model.d_model % model.heads == 0,
       "model.d_model must be a multiple of model.heads");
  need(model.dropout >= 0 && model.dropout < 1, "model.dropout must be in [0, 1)");
  need(model.window >= 1, "model.window must be >= 1");
  need(train.batch >= 1 && train.iterations >= 0, "train.batch >= 1, train.iterations >= 0");
  need(train.lr > 0 && train.lr_step >= 1 && train.lr_gamma > 0, "train.lr, lr_step, lr_gamma > 0");
  need(train.average_from >= -1, "train.average_from must be an iteration >= 0, or -1 (off)");
  need(run.threads >= 1, "run.threads must be >= 1");
  need(run.timeout_s >= 1 && run.timeout_s <= 86400, "run.timeout_s must be in [1, 86400] s");
  need(data.twist_deg >= 0 && data.twist_deg <= 180, "data.twist_deg must be in [0, 180]");
  need(data.twist_rate_dps >= 0 && data.twist_rate_dps <= 1000,
       "data.twist_rate_dps must be in [0, 1000]");
  need(data.speed_min > 0 && data.speed_min <= data.speed_max && data.speed_max <= 4,
       "data.speed_min and speed_max must satisfy 0 < speed_min <= speed_max <= 4");
  need((data.stature_min_m == 0 && data.stature_max_m == 0) ||
           (data.stature_min_m >= 1.0 && data.stature_min_m <= data.stature_max_m &&
            data.stature_max_m <= 2.3),
       "data.stature_min_m and stature_max_m must both be 0 (off) or satisfy 1.0 <= min <= max "
       "<= 2.3 metres");
  need(data.limb_ratio >= 0 && data.limb_ratio <= 0.3, "data.limb_ratio must be in [0, 0.3]");
  need(data.offset_cm >= 0 && data.offset_cm <= 30 && data.offset_deg >= 0 && data.offset_deg <= 90,
       "data.offset_cm must be in [0, 30] and data.offset_deg in [0, 90]");
  need(data.noise_cm >= 0 && data.noise_cm <= 10 && data.noise_deg >= 0 && data.noise_deg <= 30,
       "data.noise_cm must be in [0, 10] and data.noise_deg in [0, 30]");
  need(data.dropout >= 0 && data.dropout <= 1 && data.dropout_frames >= 0 &&
           data.dropout_frames <= 600,
       "data.dropout must be in [0, 1] and data.dropout_frames in [0, 600]");
  need(run.device == "auto" || run.device == "cpu" || run.device == "cuda",
       "run.device must be auto, cpu or cuda");
  need(
      run.val_every >= 1 && run.checkpoint_every >= 1 && run.log_every >= 1 && run.val_windows >= 1,
      "run.val_every, checkpoint_every, log_every, val_windows must be >= 1");
}

void SetDatasetLoader(WindowSourceFactory factory) { Loader() = std::move(factory); }
bool HasDatasetLoader() { return static_cast<bool>(Loader()); }

void OpenWindowSources(const TrainConfig& cfg, std::unique_ptr<WindowSource>* train,
                       std::unique_ptr<WindowSource>* val) {
  if (cfg.data.synthetic) {
    const auto seed = static_cast<std::uint64_t>(cfg.run.seed);
    *train = std::make_unique<SyntheticWindowSource>(
        cfg.data.synthetic_sequences, cfg.data.synthetic_frames, seed, cfg.data.synthetic_pelvis);
    *val = std::make_unique<SyntheticWindowSource>(std::max(4, cfg.data.synthetic_sequences / 8),
                                                   cfg.data.synthetic_frames, seed + 1000003,
                                                   cfg.data.synthetic_pelvis);
    return;
  }
  if (cfg.data.train.empty())
    throw Error("config: data.train is empty (set a prepared dataset, or data.synthetic=true)");
  if (!Loader())
    throw Error(
        "config: data.train is set but no dataset loader is built in; use "
        "data.synthetic=true until the data engine registers one");
  *train = Loader()(cfg.data.train, cfg.data, cfg.data.augment);
  if (!*train) throw Error(cfg.data.train + ": the dataset loader returned nothing");
  val->reset();
  if (!cfg.data.val.empty()) *val = Loader()(cfg.data.val, cfg.data, false);
}

void TuneMallocForTraining() {
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 64 << 20);
}

}  // namespace ap
