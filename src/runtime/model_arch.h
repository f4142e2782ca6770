// The AvatarPoser network's architecture, shared by the trainer (offline/train, ModelConfig) and
// the runtime (NetworkConfig): the variant, the sizes and the ablation flags, and their JSON
// (the "model" object of the training config, also stored in every weights file's metadata).
#pragma once

#include <nlohmann/json_fwd.hpp>
#include <string>

namespace ap {

// "paper": Transformer, output at the last frame; "streaming": causal Transformer, an output at
// every frame; "gru": the LoBSTR-GRU baseline (recurrent over the window, every frame
// supervised); "vae": the VAE-HMD baseline (conditional VAE of the pose given the flattened
// window; the runtime runs its decoder with z = 0).
enum class Variant { kPaper, kStreaming, kGru, kVae };

const char* VariantName(Variant v);  // "paper", "streaming", "gru", "vae"
// Parses a VariantName; false for anything else.
bool ParseVariant(const std::string& name, Variant* out);

struct ModelArch {
  Variant variant = Variant::kPaper;
  int input_dim = 54;  // 54 (head + wrists) or 72 (with the pelvis tracker)
  int d_model = 256;
  int layers = 3;
  int heads = 8;
  int ff = 2048;
  int stabilizer_hidden = 256;
  int decoder_hidden = 256;
  int window = 40;
  // Ablations (paper Table 3). stabilizer = false: no Stabilizer; the pelvis orientation comes
  // from the tracked head through the predicted spine chain. predict_translation: also regress
  // the pelvis position relative to the head (outputs 132..134) instead of placing the body by FK.
  bool stabilizer = true;
  bool predict_translation = false;
  int latent_dim = 32;  // vae: size of the latent code z (0 at inference)
  // Also predict whether each foot stands (outputs foot_contact_column() and the one after it:
  // left and right logits), trained on the ground truth's contacts; the runtime's foot planting
  // holds a foot while its probability says it stands (docs/training.md "Foot contacts").
  bool foot_contacts = false;

  bool causal() const { return variant == Variant::kStreaming; }
  bool transformer() const { return variant == Variant::kPaper || variant == Variant::kStreaming; }
  // Trained on every frame of the window (else on its last frame).
  bool all_frames() const { return variant == Variant::kStreaming || variant == Variant::kGru; }
  int foot_contact_column() const { return predict_translation ? 135 : 132; }
  int output_dim() const { return foot_contact_column() + (foot_contacts ? 2 : 0); }
  // Width of the hidden state the heads read.
  int heads_input() const { return variant == Variant::kVae ? d_model + latent_dim : d_model; }
};

// Every field under its key, the variant by name.
nlohmann::json ModelArchToJson(const ModelArch& arch);
// Reads the fields from a "model" object (other keys are ignored): a missing key, a value of the
// wrong type, an integer beyond +-2^30 or an unknown variant throws ap::Error "<where><key> ...",
// e.g. where = "model.json: config model.". stabilizer, predict_translation and latent_dim came
// with the ablations and baselines: absent (older weights files), they keep their defaults.
ModelArch ModelArchFromJson(const nlohmann::json& model, const std::string& where);

}  // namespace ap
