// The entries of a weights file's "__metadata__" (docs/weights-format.md, "Metadata keys"): their
// keys, and how each is written and read. The trainer's export, the rewriters (`avatarposer
// seal`, `avatarposer smooth`) and the loader (PoseNetwork) all go through here.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "runtime/kernels.h"
#include "runtime/model_arch.h"
#include "runtime/smoothing.h"

namespace ap {

// Key -> value, as SafeTensors::metadata() holds it.
using WeightsMetadata = std::map<std::string, std::string>;
using MetadataEntry = std::pair<std::string, std::string>;

constexpr char kFormatKey[] = "format";                 // "avatarposer"
constexpr char kFormatVersionKey[] = "format_version";  // "1"
// Copies of the config's model.variant, model.input_dim and model.window (a load checks that
// they agree); without a config, variant, window and heads say what the shapes do not tell.
constexpr char kVariantKey[] = "variant";
constexpr char kInputDimKey[] = "input_dim";
constexpr char kWindowKey[] = "window";
constexpr char kHeadsKey[] = "heads";
constexpr char kIterationKey[] = "iteration";  // training iterations behind the weights
constexpr char kConfigKey[] = "config";        // the training configuration's JSON
constexpr char kSelfCheckKey[] = "self_check";
constexpr char kPrecisionKey[] = "precision";
constexpr char kSmoothingKey[] = "smoothing";

// ---- writing ----

// The exporter's entries: format, format_version, variant, input_dim, window, iteration and
// config (`config_json`, the training configuration whose "model" object is `arch`).
WeightsMetadata ExportMetadata(const ModelArch& arch, long long iteration,
                               const std::string& config_json);
// "v1" and the network's outputs on the probe window (PoseNetwork::SelfCheckOutputs).
MetadataEntry SelfCheckEntry(const std::vector<float>& outputs);
MetadataEntry PrecisionEntry(kernels::Precision p);
MetadataEntry SmoothingEntry(const SmoothingParams& p);

// ---- reading ----
// Each throws ap::Error naming `origin` (the file) and the key for a malformed value.

// The architecture in config's "model" object, checked against the variant, input_dim and
// window entries where present; nullopt without a config.
std::optional<ModelArch> ReadConfigArch(const WeightsMetadata& meta, const std::string& origin);
// Without a config: the variant, heads and window entries (each required), into `arch`.
void ReadArchEntries(const WeightsMetadata& meta, const std::string& origin, ModelArch* arch);
// The self-check's stored outputs, `outputs` numbers; nullopt when the file has none.
std::optional<std::vector<double>> ReadSelfCheck(const WeightsMetadata& meta,
                                                 const std::string& origin, int outputs);
std::optional<kernels::Precision> ReadPrecision(const WeightsMetadata& meta,
                                                const std::string& origin);
SmoothingParams ReadSmoothing(const WeightsMetadata& meta,
                              const std::string& origin);  // off: absent

}  // namespace ap
