// EngineFlags; see engine_flags.h.
#include "engine_flags.h"

#include <filesystem>

#include "command.h"

#include "core/error.h"

namespace ap::tool {

std::string DefaultModel() {
  if (std::filesystem::exists("models/avatarposer.safetensors"))
    return "models/avatarposer.safetensors";
  return AP_DEFAULT_MODEL;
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
