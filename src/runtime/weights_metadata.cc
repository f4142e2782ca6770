// The weights file's metadata entries, written and read; see weights_metadata.h.
#include "runtime/weights_metadata.h"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"

namespace ap {

namespace {

int ParseIntEntry(const WeightsMetadata& meta, const std::string& origin, const char* key) {
  const std::string& v = meta.at(key);
  std::size_t pos = 0;
  long long x = 0;
  try {
    x = std::stoll(v, &pos);
  } catch (const std::exception&) {
    pos = 0;
  }
  if (pos == 0 || pos != v.size())
    throw Error(origin + ": metadata '" + key + "' = '" + v + "' is not an integer");
  if (x < -(1ll << 30) || x > (1ll << 30))
    throw Error(origin + ": metadata '" + key + "' = '" + v + "' is out of range");
  return static_cast<int>(x);
}

}  // namespace

WeightsMetadata ExportMetadata(const ModelArch& arch, long long iteration,
                               const std::string& config_json) {
  return {{kFormatKey, "avatarposer"},
          {kFormatVersionKey, "1"},
          {kVariantKey, VariantName(arch.variant)},
          {kInputDimKey, std::to_string(arch.input_dim)},
          {kWindowKey, std::to_string(arch.window)},
          {kIterationKey, std::to_string(iteration)},
          {kConfigKey, config_json}};
}

MetadataEntry SelfCheckEntry(const std::vector<float>& outputs) {
  std::string s = "v1";
  char buf[32];
  for (float x : outputs) {
    std::snprintf(buf, sizeof buf, " %.9g", static_cast<double>(x));
    s += buf;
  }
  return {kSelfCheckKey, s};
}

MetadataEntry PrecisionEntry(kernels::Precision p) {
  return {kPrecisionKey, kernels::PrecisionName(p)};
}

MetadataEntry SmoothingEntry(const SmoothingParams& p) {
  return {kSmoothingKey, SmoothingToString(p)};
}

std::optional<ModelArch> ReadConfigArch(const WeightsMetadata& meta, const std::string& origin) {
  const auto it = meta.find(kConfigKey);
  if (it == meta.end()) return std::nullopt;
  const nlohmann::json j = nlohmann::json::parse(it->second, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    throw Error(origin + ": metadata 'config' is not a JSON object");
  const auto m = j.find("model");
  if (m == j.end() || !m->is_object())
    throw Error(origin + ": metadata 'config' has no \"model\" object");
  const ModelArch arch = ModelArchFromJson(*m, origin + ": config model.");
  const auto v = meta.find(kVariantKey);
  if (v != meta.end() && v->second != VariantName(arch.variant))
    throw Error(origin + ": metadata variant '" + v->second + "' does not match config '" +
                VariantName(arch.variant) + "'");
  for (const char* key : {kInputDimKey, kWindowKey}) {
    const int want = std::string(key) == kWindowKey ? arch.window : arch.input_dim;
    const auto e = meta.find(key);
    if (e != meta.end() && ParseIntEntry(meta, origin, key) != want)
      throw Error(origin + ": metadata " + key + " " + e->second + " does not match config " +
                  std::to_string(want));
  }
  return arch;
}

void ReadArchEntries(const WeightsMetadata& meta, const std::string& origin, ModelArch* arch) {
  for (const char* key : {kVariantKey, kHeadsKey, kWindowKey})
    if (!meta.count(key))
      throw Error(origin + ": no config in __metadata__ and no metadata '" + key +
                  "': the tensors' shapes do not tell the " + key);
  const std::string& variant = meta.at(kVariantKey);
  if (!ParseVariant(variant, &arch->variant))
    throw Error(origin + ": metadata 'variant' = '" + Printable(variant) +
                "' is not paper, streaming, gru or vae");
  arch->heads = ParseIntEntry(meta, origin, kHeadsKey);
  arch->window = ParseIntEntry(meta, origin, kWindowKey);
}

std::optional<std::vector<double>> ReadSelfCheck(const WeightsMetadata& meta,
                                                 const std::string& origin, int outputs) {
  const auto it = meta.find(kSelfCheckKey);
  if (it == meta.end()) return std::nullopt;
  std::istringstream in(it->second);
  std::string version;
  std::vector<double> stored;
  in >> version;
  for (double x; in >> x;) stored.push_back(x);
  if (version != "v1" || !in.eof() || static_cast<int>(stored.size()) != outputs)
    throw Error(origin + ": metadata '" + kSelfCheckKey + "' is not \"v1\" and " +
                std::to_string(outputs) + " numbers");
  return stored;
}

std::optional<kernels::Precision> ReadPrecision(const WeightsMetadata& meta,
                                                const std::string& origin) {
  const auto it = meta.find(kPrecisionKey);
  if (it == meta.end()) return std::nullopt;
  kernels::Precision p = kernels::Precision::kF32;
  if (!kernels::ParsePrecision(it->second, &p))
    throw Error(origin + ": metadata '" + kPrecisionKey + "' = '" + Printable(it->second) +
                "' is not f32, bf16 or int8");
  return p;
}

SmoothingParams ReadSmoothing(const WeightsMetadata& meta, const std::string& origin) {
  const auto it = meta.find(kSmoothingKey);
  if (it == meta.end()) return {};
  try {
    return ParseSmoothing(it->second);
  } catch (const Error& e) {
    throw Error(origin + ": metadata " + e.what());
  }
}

}  // namespace ap
