// EngineFlags; see engine_flags.h.
#include "engine_flags.h"

#include <filesystem>

#include "command.h"

#include "core/error.h"

namespace ap::tool {

std::string DefaultModel() {
  const std::string file = "avatarposer.safetensors";
  if (std::filesystem::exists("models/" + file)) return "models/" + file;
  const std::filesystem::path installed =  // PREFIX/bin/avatarposer: PREFIX/share/avatarposer
      std::filesystem::path(SelfPath()).parent_path().parent_path() / "share" / "avatarposer" /
      "models" / file;
  if (std::filesystem::exists(installed)) return installed.lexically_normal().string();
  return AP_DEFAULT_MODEL;
}

void MethodFlags::Add(CLI::App& app) {
  app.add_option("--method", method,
                 "network (the trained model), ik-only (the procedural IK baseline) or knn "
                 "(nearest training frames); docs/baselines.md")
      ->capture_default_str()
      ->check(CLI::IsMember(MethodNames()));
  app.add_option("--model", model, "--method network: the weights file")->capture_default_str();
  app.add_option("--knn-data", knn_data,
                 "--method knn: the training set, e.g. data/prepared/p1-train.apds#train");
  app.add_option("--knn-k", knn_k, "--method knn: neighbours blended")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_option("--knn-stride", knn_stride, "--method knn: keep every N-th training frame")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
}

MethodOptions MethodFlags::Options(const LoadOptions& load) const {
  MethodOptions o;
  if (!ParseMethod(method, &o.kind))
    throw UsageError("--method must be network, ik-only or knn, not '" + Printable(method) + "'");
  if (o.kind == MethodKind::kNetwork && model.empty())
    throw UsageError("--method network needs --model");
  if (o.kind == MethodKind::kKnn && knn_data.empty())
    throw UsageError("--method knn needs --knn-data (e.g. TRAIN.apds#train)");
  o.model = model;
  o.load = load;
  o.knn_data = knn_data;
  o.knn_stride = knn_stride;
  o.knn.k = knn_k;
  return o;
}

void EngineFlags::Add(CLI::App& app, const std::string& ik_help) {
  app.add_option("--ik", ik, ik_help)->capture_default_str();
  app.add_option(
         "--smoothing", smoothing,
         "output filter: model (the weights file's own), off, or MIN_HZ,BETA[,D_CUTOFF_HZ], "
         "optionally per body part as in 24,0,1;legs=8,0,1 (a One Euro filter; "
         "docs/runtime.md)")
      ->capture_default_str();
  app.add_option("--floor", floor,
                 "on: a foot the model puts below the floor (y = 0) is lifted onto it by a leg "
                 "IK; plant: that, and a foot that stands is held where it landed until the "
                 "pose lifts it (no sliding); off (with --ik on only: --ik off is the method's "
                 "pose alone)")
      ->capture_default_str();
  app.add_option("--plant-follow", plant_follow_s,
                 "with --floor plant: seconds over which a held foot eases toward the pose's "
                 "foot (0: held where it landed; docs/ik.md \"Planted feet\")")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--pelvis", pelvis,
                 "four-input models, with --ik on: on: the body is placed by the tracked pelvis "
                 "and the spine bends to meet the tracked head; off: the body hangs under the "
                 "head as with three inputs")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  app.add_option("--precision", precision,
                 "the network's matrix products: auto (the precision the weights file was "
                 "validated at, else f32), f32, bf16 or int8 (docs/runtime.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "f32", "bf16", "int8"}));
}

LoadOptions EngineFlags::Load() const {
  LoadOptions o;
  kernels::Precision p = kernels::Precision::kF32;
  if (precision == "auto") return o;
  if (!kernels::ParsePrecision(precision, &p))
    throw ap::tool::UsageError("--precision must be auto, f32, bf16 or int8, not '" +
                               Printable(precision) + "'");
  o.precision = p;
  return o;
}

EngineOptions EngineFlags::Options() const {
  EngineOptions o;
  if (ik == "off") {
    o.ik = false;
  } else if (ik == "adam") {
    o.ik_method = IkMethod::kAdam;
  } else if (ik == "lm") {
    o.ik_method = IkMethod::kLevenbergMarquardt;
  } else if (ik != "on" && ik != "analytic") {
    throw ap::tool::UsageError("--ik must be on, off, adam or lm, not '" + ik + "'");
  }
  if (floor != "on" && floor != "plant" && floor != "off")
    throw ap::tool::UsageError("--floor must be on, plant or off, not '" + floor + "'");
  o.floor_ik = floor != "off" && o.ik;  // --ik off: the method's pose alone
  o.foot_plant = floor == "plant" && o.ik;
  o.plant_follow_s = plant_follow_s;
  o.pelvis_ik = pelvis == "on" && o.ik;
  if (smoothing != "model") {
    try {
      o.smoothing = ParseSmoothing(smoothing);
    } catch (const Error& e) {
      throw ap::tool::UsageError(std::string("--smoothing: ") + e.what());
    }
  }
  return o;
}

}  // namespace ap::tool
