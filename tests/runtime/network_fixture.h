// Test helpers shared by the runtime tests: the small architectures of model_fixtures.h as
// runtime configs, random weights of a network configuration, named as the trainer exports them,
// written to a safetensors file with the training config.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "../model_fixtures.h"
#include "core/error.h"
#include "core/safetensors.h"
#include "runtime/network.h"

namespace ap {

using Tensors = std::map<std::string, std::pair<std::vector<std::int64_t>, std::vector<float>>>;

inline std::string ConfigJson(const NetworkConfig& c) {
  std::ostringstream o;
  o << "{\"model\": {\"variant\": \"" << VariantName(c.variant)
    << "\", \"input_dim\": " << c.input_dim << ", \"d_model\": " << c.d_model
    << ", \"layers\": " << c.layers << ", \"heads\": " << c.heads << ", \"ff\": " << c.ff
    << ", \"stabilizer_hidden\": " << c.stabilizer_hidden
    << ", \"decoder_hidden\": " << c.decoder_hidden << ", \"window\": " << c.window
    << ", \"dropout\": 0.1}, \"train\": {\"batch\": 256}}";
  return o.str();
}

// The tiny network of the given variant (model_fixtures.h): fast under any sanitizer.
inline NetworkConfig TinyConfig(Variant variant) {
  return test::WithArch<NetworkConfig>(test::TinyArch(variant));
}

// Random tensors of a network with config c (names as the trainer exports them).
inline Tensors RandomTensors(const NetworkConfig& c, std::uint32_t seed, float scale = 0.3f) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.f, 1.f);
  Tensors t;
  auto add = [&](const std::string& name, std::vector<std::int64_t> shape, float s, float mean) {
    std::int64_t numel = 1;
    for (auto d : shape) numel *= d;
    std::vector<float> v(static_cast<std::size_t>(numel));
    for (float& x : v) x = mean + s * n(rng);
    t[name] = {shape, v};
  };
  const std::int64_t D = c.d_model, F = c.input_dim, FF = c.ff;
  auto lin = [&](const std::string& p, std::int64_t out, std::int64_t in) {
    add(p + ".weight", {out, in}, scale / std::sqrt(static_cast<float>(in)) * 2.f, 0.f);
    add(p + ".bias", {out}, 0.1f, 0.f);
  };
  lin("linear_embedding", D, F);
  for (int l = 0; l < c.layers; ++l) {
    const std::string p = "transformer_encoder.layers." + std::to_string(l) + ".";
    add(p + "self_attn.in_proj_weight", {3 * D, D}, 2.f / std::sqrt(static_cast<float>(D)), 0.f);
    add(p + "self_attn.in_proj_bias", {3 * D}, 0.1f, 0.f);
    lin(p + "self_attn.out_proj", D, D);
    lin(p + "linear1", FF, D);
    lin(p + "linear2", D, FF);
    add(p + "norm1.weight", {D}, 0.1f, 1.f);
    add(p + "norm1.bias", {D}, 0.1f, 0.f);
    add(p + "norm2.weight", {D}, 0.1f, 1.f);
    add(p + "norm2.bias", {D}, 0.1f, 0.f);
  }
  lin("stabilizer.0", c.stabilizer_hidden, D);
  lin("stabilizer.2", 6, c.stabilizer_hidden);
  lin("joint_rotation_decoder.0", c.decoder_hidden, D);
  lin("joint_rotation_decoder.2", 126, c.decoder_hidden);
  return t;
}

// The message of the ap::Error that f throws ("" when it throws none).
inline std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

inline void WriteTensors(const std::string& path, const Tensors& t, const std::string& config_json,
                         const std::map<std::string, std::string>& extra_meta = {}) {
  SafeTensorsWriter w;
  for (const auto& [name, v] : t) w.Add(name, v.first, v.second.data());
  if (!config_json.empty()) w.SetMetadata("config", config_json);
  for (const auto& [k, v] : extra_meta) w.SetMetadata(k, v);
  w.Write(path);
}

}  // namespace ap
