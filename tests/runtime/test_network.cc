// The runtime network without libtorch: weight-file errors (missing, truncated, missing tensor,
// wrong shape, config mismatch), a hand-computed tiny model, Forward against a naive
// double-precision reference (both variants, growing windows, odd sizes), streams against
// Forward and against a sliding-window reference, and the AVX-512 kernels against the portable
// ones.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <tuple>

#include "../file_fixtures.h"
#include "core/error.h"
#include "core/safetensors.h"
#include "network_fixture.h"
#include "runtime/kernels.h"
#include "runtime/network.h"

namespace ap {
namespace {

namespace fs = std::filesystem;
std::string TempPath(const std::string& name) {
  return test::ScratchDir() / ("ap_network_" + name);
}

// The architecture whose sizes are not multiples of 16 (every kernel tail), as a runtime config.
NetworkConfig OddConfig(Variant variant) {
  return test::WithArch<NetworkConfig>(test::OddArch(variant));
}

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// ---- a naive double-precision reference of the network ----

struct Reference {
  NetworkConfig c;
  std::map<std::string, std::vector<double>> p;
  explicit Reference(const NetworkConfig& cfg, const Tensors& t) : c(cfg) {
    for (const auto& [name, v] : t) p[name] = std::vector<double>(v.second.begin(), v.second.end());
  }
  using Rows = std::vector<std::vector<double>>;
  Rows Lin(const Rows& x, const std::string& name) const {
    const auto& w = p.at(name + ".weight");
    const auto& b = p.at(name + ".bias");
    const std::size_t n = b.size(), k = x[0].size();
    Rows y(x.size(), std::vector<double>(n));
    for (std::size_t i = 0; i < x.size(); ++i)
      for (std::size_t j = 0; j < n; ++j) {
        double s = b[j];
        for (std::size_t l = 0; l < k; ++l) s += x[i][l] * w[j * k + l];
        y[i][j] = s;
      }
    return y;
  }
  void Ln(Rows& x, const std::string& name) const {
    const auto& g = p.at(name + ".weight");
    const auto& b = p.at(name + ".bias");
    for (auto& r : x) {
      double m = 0, v = 0;
      for (double e : r) m += e;
      m /= static_cast<double>(r.size());
      for (double e : r) v += (e - m) * (e - m);
      v /= static_cast<double>(r.size());
      for (std::size_t j = 0; j < r.size(); ++j)
        r[j] = (r[j] - m) / std::sqrt(v + 1e-5) * g[j] + b[j];
    }
  }
  // Outputs [N, 132] of every frame of x [N, input_dim]; frame i attends to frame j at every
  // layer when visible(i, j).
  Rows Run(const Rows& x, const std::function<bool(int, int)>& visible) const {
    const int D = c.d_model, H = c.heads, hd = D / H;
    const int N = static_cast<int>(x.size());
    Rows h = Lin(x, "linear_embedding");
    for (int l = 0; l < c.layers; ++l) {
      const std::string pre = "transformer_encoder.layers." + std::to_string(l) + ".";
      const auto& w = p.at(pre + "self_attn.in_proj_weight");
      const auto& bi = p.at(pre + "self_attn.in_proj_bias");
      Rows qkv(N, std::vector<double>(3 * D));
      for (int i = 0; i < N; ++i)
        for (int j = 0; j < 3 * D; ++j) {
          double s = bi[j];
          for (int k = 0; k < D; ++k) s += h[i][k] * w[j * D + k];
          qkv[i][j] = s;
        }
      Rows att(N, std::vector<double>(D, 0.0));
      for (int hh = 0; hh < H; ++hh)
        for (int i = 0; i < N; ++i) {
          std::vector<double> s(N, -1e300);
          double mx = -1e300;
          for (int j = 0; j < N; ++j) {
            if (!visible(i, j)) continue;
            double d = 0;
            for (int k = 0; k < hd; ++k) d += qkv[i][hh * hd + k] * qkv[j][D + hh * hd + k];
            s[j] = d / std::sqrt(static_cast<double>(hd));
            mx = std::max(mx, s[j]);
          }
          double sum = 0;
          for (int j = 0; j < N; ++j) {
            s[j] = visible(i, j) ? std::exp(s[j] - mx) : 0.0;
            sum += s[j];
          }
          for (int j = 0; j < N; ++j)
            for (int k = 0; k < hd; ++k)
              att[i][hh * hd + k] += s[j] / sum * qkv[j][2 * D + hh * hd + k];
        }
      Rows a = Lin(att, pre + "self_attn.out_proj");
      for (int i = 0; i < N; ++i)
        for (int k = 0; k < D; ++k) a[i][k] += h[i][k];
      Ln(a, pre + "norm1");
      Rows f = Lin(a, pre + "linear1");
      for (auto& r : f)
        for (double& e : r) e = std::max(e, 0.0);
      Rows g = Lin(f, pre + "linear2");
      for (int i = 0; i < N; ++i)
        for (int k = 0; k < D; ++k) g[i][k] += a[i][k];
      Ln(g, pre + "norm2");
      h = g;
    }
    auto mlp = [&](const std::string& name) {
      Rows t = Lin(h, name + ".0");
      for (auto& r : t)
        for (double& e : r) e = std::max(e, 0.0);
      return Lin(t, name + ".2");
    };
    Rows s = mlp("stabilizer"), d = mlp("joint_rotation_decoder");
    Rows out(N);
    for (int i = 0; i < N; ++i) {
      out[i] = s[i];
      out[i].insert(out[i].end(), d[i].begin(), d[i].end());
    }
    return out;
  }
  // The last frame's outputs of Forward on a window.
  std::vector<double> Forward(const Rows& window) const {
    const bool causal = c.causal();
    return Run(window, [causal](int i, int j) { return !causal || j <= i; }).back();
  }
};

Reference::Rows RandomFrames(int n, int dim, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  Reference::Rows x(n, std::vector<double>(dim));
  for (auto& r : x)
    for (double& e : r) e = g(rng);
  return x;
}

std::vector<float> Flat(const Reference::Rows& x, std::size_t begin, std::size_t end) {
  std::vector<float> f;
  for (std::size_t i = begin; i < end; ++i)
    for (double e : x[i]) f.push_back(static_cast<float>(e));
  return f;
}

double MaxDiff(const float* a, const std::vector<double>& b) {
  double m = 0;
  for (std::size_t i = 0; i < b.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

std::vector<kernels::Isa> Isas() {
  std::vector<kernels::Isa> v = {kernels::Isa::kPortable};
  if (kernels::BestIsa() == kernels::Isa::kAvx512) v.push_back(kernels::Isa::kAvx512);
  return v;
}

// Loads with the given kernels, restoring the default afterwards.
PoseNetwork LoadWith(const std::string& path, kernels::Isa isa) {
  const kernels::Isa old = kernels::DefaultIsa();
  kernels::SetDefaultIsa(isa);
  PoseNetwork net = PoseNetwork::Load(path);
  kernels::SetDefaultIsa(old);
  return net;
}

// ---- weight-file errors ----

TEST(NetworkLoad, MissingFileNamesThePath) {
  const std::string path = TempPath("does_not_exist.safetensors");
  const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
  EXPECT_TRUE(Contains(e, path)) << e;
  EXPECT_TRUE(Contains(e, "cannot open")) << e;
}

TEST(NetworkLoad, TruncatedFile) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  const std::string path = TempPath("truncated.safetensors");
  WriteTensors(path, RandomTensors(c, 1), ConfigJson(c));
  ASSERT_NO_THROW(PoseNetwork::Load(path));
  const auto size = fs::file_size(path);
  for (std::uintmax_t keep :
       {std::uintmax_t(0), std::uintmax_t(5), std::uintmax_t(40), size / 2, size - 1}) {
    fs::resize_file(path, keep);
    const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
    EXPECT_TRUE(Contains(e, path)) << keep << ": " << e;
    EXPECT_TRUE(Contains(e, "truncated") || Contains(e, "JSON")) << keep << ": " << e;
    WriteTensors(path, RandomTensors(c, 1), ConfigJson(c));
  }
}

TEST(NetworkLoad, MissingTensor) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  for (const std::string name :
       {"transformer_encoder.layers.1.linear2.bias", "linear_embedding.weight",
        "joint_rotation_decoder.2.weight", "transformer_encoder.layers.0.norm1.weight"}) {
    Tensors t = RandomTensors(c, 2);
    t.erase(name);
    const std::string path = TempPath("missing.safetensors");
    WriteTensors(path, t, ConfigJson(c));
    const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
    EXPECT_TRUE(Contains(e, path)) << e;
    EXPECT_TRUE(Contains(e, "'" + name + "' is missing")) << e;
  }
}

TEST(NetworkLoad, WrongShape) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  Tensors t = RandomTensors(c, 3);
  t["transformer_encoder.layers.0.linear1.weight"] = {{c.ff + 1, c.d_model},
                                                      std::vector<float>((c.ff + 1) * c.d_model)};
  const std::string path = TempPath("shape.safetensors");
  WriteTensors(path, t, ConfigJson(c));
  const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
  EXPECT_TRUE(Contains(e, "'transformer_encoder.layers.0.linear1.weight' has shape [41, 24]")) << e;
  EXPECT_TRUE(Contains(e, "needs [40, 24]")) << e;

  Tensors u = RandomTensors(c, 3);
  u["stabilizer.2.bias"] = {{7}, std::vector<float>(7)};
  WriteTensors(path, u, ConfigJson(c));
  EXPECT_TRUE(
      Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "'stabilizer.2.bias' has shape [7]"));
}

TEST(NetworkLoad, ConfigDoesNotMatchTensors) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  const std::string path = TempPath("config.safetensors");
  const Tensors t = RandomTensors(c, 4);
  {  // config says 3 layers, the file has 2
    NetworkConfig bad = c;
    bad.layers = 3;
    WriteTensors(path, t, ConfigJson(bad));
    const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
    EXPECT_TRUE(Contains(e, "'transformer_encoder.layers.2.self_attn.in_proj_weight' is missing"))
        << e;
  }
  {  // config says 1 layer, the file has 2
    NetworkConfig bad = c;
    bad.layers = 1;
    WriteTensors(path, t, ConfigJson(bad));
    const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
    EXPECT_TRUE(Contains(e, "unexpected tensor 'transformer_encoder.layers.1.")) << e;
  }
  {  // another d_model
    NetworkConfig bad = c;
    bad.d_model = 30;
    WriteTensors(path, t, ConfigJson(bad));
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "d_model 30"));
  }
  {  // heads that do not divide d_model, an unknown variant, a broken JSON
    NetworkConfig bad = c;
    bad.heads = 5;
    WriteTensors(path, t, ConfigJson(bad));
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "multiple of heads"));
    std::string unknown = ConfigJson(c);
    unknown.replace(unknown.find("\"paper\""), 7, "\"bidirectional\"");
    WriteTensors(path, t, unknown);
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "variant"));
    WriteTensors(path, t, "{\"model\": ");
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "not a JSON object"));
    WriteTensors(path, t, ConfigJson(c), {{"variant", "streaming"}});
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "does not match"));
  }
  {  // a weight far beyond any trained network's (found by fuzz_weights: infinite outputs)
    Tensors u = t;
    u["linear_embedding.weight"].second[5] = 1.8e37f;
    WriteTensors(path, u, ConfigJson(c));
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "beyond +-1e6"));
  }
  {  // a non-finite weight
    Tensors u = t;
    u["transformer_encoder.layers.1.linear1.bias"].second[3] = std::nanf("");
    WriteTensors(path, u, ConfigJson(c));
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "non-finite value at index 3"));
  }
}

TEST(NetworkLoad, ConfigInferredWithoutMetadata) {
  const NetworkConfig c = OddConfig(Variant::kStreaming);
  const std::string path = TempPath("nometa.safetensors");
  WriteTensors(path, RandomTensors(c, 5), "",
               {{"heads", "3"}, {"variant", "streaming"}, {"window", "9"}});
  PoseNetwork net = PoseNetwork::Load(path);
  EXPECT_EQ(net.config().d_model, 24);
  EXPECT_EQ(net.config().layers, 2);
  EXPECT_EQ(net.config().heads, 3);
  EXPECT_EQ(net.config().ff, 40);
  EXPECT_EQ(net.config().input_dim, 7);
  EXPECT_EQ(net.config().window, 9);
  EXPECT_TRUE(net.config().causal());
}

TEST(NetworkLoad, NoMetadataNeedsWhatTheShapesCannotTell) {
  const NetworkConfig c = OddConfig(Variant::kStreaming);
  const std::string path = TempPath("nometa-missing.safetensors");
  WriteTensors(path, RandomTensors(c, 5), "");  // no config, no heads: was loaded as 8 heads
  EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "no metadata 'variant'"));
  WriteTensors(path, RandomTensors(c, 5), "", {{"variant", "streaming"}, {"window", "9"}});
  EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "no metadata 'heads'"));
  WriteTensors(path, RandomTensors(c, 5), "",
               {{"heads", "4294967299"}, {"variant", "streaming"}, {"window", "9"}});
  EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "out of range"));
}

TEST(NetworkLoad, ConfigIntegersAreNotTruncated) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  const std::string path = TempPath("wide-ints.safetensors");
  std::string json = ConfigJson(c);
  // layers 2^32 + 2 was read as 2 (int truncation), a 2^40 d_model as 0.
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"\"layers\": 2", "\"layers\": 4294967298"},
           {"\"d_model\": 24", "\"d_model\": 1099511627776"},
           {"\"heads\": 3", "\"heads\": -4294967293"}}) {
    std::string bad = json;
    ASSERT_NE(bad.find(from), std::string::npos) << from;
    bad.replace(bad.find(from), from.size(), to);
    WriteTensors(path, RandomTensors(c, 7), bad);
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path); }), "out of range")) << to;
  }
}

// One field table writes and reads the architecture (the trainer's config and the loader):
// every field survives the round trip, the variant by name, and errors name the key.
TEST(ModelArch, JsonRoundTripsEveryField) {
  ModelArch a;
  a.variant = Variant::kVae;
  a.input_dim = 72;
  a.d_model = 40;
  a.layers = 5;
  a.heads = 4;
  a.ff = 96;
  a.stabilizer_hidden = 12;
  a.decoder_hidden = 20;
  a.window = 9;
  a.stabilizer = false;
  a.predict_translation = true;
  a.latent_dim = 6;
  a.foot_contacts = true;
  const nlohmann::json j = ModelArchToJson(a);
  EXPECT_EQ(j.size(), 13u);
  EXPECT_EQ(j["variant"], "vae");
  EXPECT_EQ(ModelArchToJson(ModelArchFromJson(j, "model.")), j);
  for (Variant v : {Variant::kPaper, Variant::kStreaming, Variant::kGru, Variant::kVae}) {
    Variant parsed = Variant::kPaper;
    ASSERT_TRUE(ParseVariant(VariantName(v), &parsed));
    EXPECT_EQ(parsed, v);
  }
  Variant unused = Variant::kPaper;
  EXPECT_FALSE(ParseVariant("lstm", &unused));
  nlohmann::json bad = j;
  bad["variant"] = "lstm";
  EXPECT_TRUE(
      Contains(ErrorOf([&] { ModelArchFromJson(bad, "model."); }),
               "model.variant must be \"paper\", \"streaming\", \"gru\" or \"vae\", not \"lstm\""));
  bad = j;
  bad.erase("d_model");
  EXPECT_TRUE(
      Contains(ErrorOf([&] { ModelArchFromJson(bad, "model."); }), "model.d_model is missing"));
  bad = j;
  bad.erase("latent_dim");  // older files: the default
  EXPECT_EQ(ModelArchFromJson(bad, "model.").latent_dim, ModelArch().latent_dim);
  bad.erase("foot_contacts");  // files from before the contacts: none
  EXPECT_FALSE(ModelArchFromJson(bad, "model.").foot_contacts);
  bad["stabilizer"] = 1;
  EXPECT_TRUE(Contains(ErrorOf([&] { ModelArchFromJson(bad, "model."); }),
                       "model.stabilizer must be a boolean"));
}

TEST(NetworkLoad, TheSelfCheckCatchesWeightsThatRunAsAnotherNetwork) {
  const NetworkConfig c = OddConfig(Variant::kPaper);  // d_model 24, heads 3, window 9
  const std::string path = TempPath("sealed.safetensors");
  const Tensors t = RandomTensors(c, 9);
  auto write = [&](const NetworkConfig& cfg, TensorDType dtype, bool seal) {
    SafeTensorsWriter w;
    for (const auto& [name, v] : t) w.Add(name, v.first, v.second.data(), dtype);
    w.SetMetadata("config", ConfigJson(cfg));
    if (seal) AddSelfCheck(&w, path);
    return w;
  };
  SafeTensorsWriter sealed = write(c, TensorDType::kF32, true);
  sealed.Write(path);
  PoseNetwork net = PoseNetwork::Load(path);
  EXPECT_EQ(net.SelfCheck(), PoseNetwork::Load(path).SelfCheck());
  // The same tensors, relabelled as another network: each would load and run differently.
  for (const auto& [what, key, value] : std::vector<std::tuple<std::string, std::string, int>>{
           {"heads", "heads", 6}, {"heads", "heads", 1}, {"window", "window", 1}}) {
    NetworkConfig other = c;
    (key == "heads" ? other.heads : other.window) = value;
    // Carry the original seal over, as a hand edit of the config would.
    SafeTensorsWriter edited = write(other, TensorDType::kF32, false);
    const SafeTensors orig = SafeTensors::Load(path);
    edited.SetMetadata(kSelfCheckKey, orig.metadata().at(kSelfCheckKey));
    edited.Write(path + ".edited");
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path + ".edited"); }), "self-check fails"))
        << what << " " << value;
    // `avatarposer seal` accepts the edit on purpose.
    RewriteWeights(path + ".edited", path + ".resealed");
    EXPECT_EQ(PoseNetwork::Load(path + ".resealed").config().heads, other.heads);
  }
  {  // F16 data relabelled BF16
    SafeTensorsWriter w = write(c, TensorDType::kF16, true);
    const std::vector<std::uint8_t> bytes = w.Serialize();
    std::uint64_t n = 0;
    std::memcpy(&n, bytes.data(), 8);
    const auto data_start = bytes.begin() + 8 + static_cast<std::ptrdiff_t>(n);
    nlohmann::json header = nlohmann::json::parse(bytes.begin() + 8, data_start);
    for (auto& [name, entry] : header.items())
      if (name != "__metadata__") entry["dtype"] = "BF16";
    std::string h = header.dump();
    h.resize((h.size() + 7) / 8 * 8, ' ');
    const std::uint64_t new_n = h.size();
    std::string text(reinterpret_cast<const char*>(&new_n), 8);
    text += h;
    text.append(data_start, bytes.end());
    std::ofstream(path + ".bf16", std::ios::binary) << text;
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path + ".bf16"); }), "self-check fails"));
  }
  {  // the data zeroed (a hand-built network may hold zeros: only the seal tells)
    Tensors zeroed = t;
    for (auto& [name, v] : zeroed)
      for (float& x : v.second) x = 0.f;
    SafeTensorsWriter w;
    for (const auto& [name, v] : zeroed) w.Add(name, v.first, v.second.data());
    w.SetMetadata("config", ConfigJson(c));
    w.SetMetadata(kSelfCheckKey, SafeTensors::Load(path).metadata().at(kSelfCheckKey));
    w.Write(path + ".zeros");
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path + ".zeros"); }), "self-check fails"));
  }
  {  // a malformed seal
    SafeTensorsWriter w = write(c, TensorDType::kF32, false);
    w.SetMetadata(kSelfCheckKey, "v1 1 2 3");
    w.Write(path + ".short");
    EXPECT_TRUE(Contains(ErrorOf([&] { PoseNetwork::Load(path + ".short"); }), "self_check"));
  }
}

TEST(NetworkLoad, OutputFilterFromMetadata) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  const std::string path = TempPath("smoothing.safetensors");
  WriteTensors(path, RandomTensors(c, 6), ConfigJson(c));
  EXPECT_FALSE(PoseNetwork::Load(path).config().smoothing.enabled());  // absent: off
  WriteTensors(path, RandomTensors(c, 6), ConfigJson(c), {{"smoothing", "20,1,1"}});
  EXPECT_EQ(SmoothingToString(PoseNetwork::Load(path).config().smoothing), "20,1,1");
  WriteTensors(path, RandomTensors(c, 6), ConfigJson(c),
               {{"smoothing", "trunk=16,0,1;legs=off;arms=24,0,1"}});
  const SmoothingParams parts = PoseNetwork::Load(path).config().smoothing;
  EXPECT_DOUBLE_EQ(parts[BodyPart::kTrunk].min_cutoff_hz, 16);
  EXPECT_FALSE(parts[BodyPart::kLegs].enabled());
  EXPECT_DOUBLE_EQ(parts[BodyPart::kArms].min_cutoff_hz, 24);
  WriteTensors(path, RandomTensors(c, 6), ConfigJson(c), {{"smoothing", "20,fast"}});
  const std::string e = ErrorOf([&] { PoseNetwork::Load(path); });
  EXPECT_TRUE(Contains(e, path)) << e;
  EXPECT_TRUE(Contains(e, "metadata smoothing '20,fast'")) << e;
}

// ---- numerics ----

// One layer, d_model 2, one head, zero queries (uniform attention), V = identity, out_proj =
// identity, zero feed-forward: h1 = LN(x_T + mean_t x_t), h2 = LN(h1); heads read h2.
TEST(NetworkNumerics, HandComputedTinyModel) {
  NetworkConfig c = TinyConfig(Variant::kPaper);  // one layer, window 4; width 2 to do by hand:
  c.input_dim = c.d_model = c.ff = c.stabilizer_hidden = c.decoder_hidden = 2;
  c.heads = 1;
  Tensors t;
  auto set = [&](const std::string& n, std::vector<std::int64_t> s, std::vector<float> v) {
    t[n] = {s, v};
  };
  set("linear_embedding.weight", {2, 2}, {1, 0, 0, 1});
  set("linear_embedding.bias", {2}, {0, 0});
  const std::string L = "transformer_encoder.layers.0.";
  // rows 0-1: Wq = 0, rows 2-3: Wk = 1, rows 4-5: Wv = identity
  set(L + "self_attn.in_proj_weight", {6, 2}, {0, 0, 0, 0, 1, 1, 1, 1, 1, 0, 0, 1});
  set(L + "self_attn.in_proj_bias", {6}, {0, 0, 0, 0, 0, 0});
  set(L + "self_attn.out_proj.weight", {2, 2}, {1, 0, 0, 1});
  set(L + "self_attn.out_proj.bias", {2}, {0, 0});
  set(L + "linear1.weight", {2, 2}, {0, 0, 0, 0});
  set(L + "linear1.bias", {2}, {0, 0});
  set(L + "linear2.weight", {2, 2}, {0, 0, 0, 0});
  set(L + "linear2.bias", {2}, {0, 0});
  for (const char* n : {"norm1", "norm2"}) {
    set(L + n + ".weight", {2}, {1, 1});
    set(L + n + ".bias", {2}, {0, 0});
  }
  set("stabilizer.0.weight", {2, 2}, {1, 0, 0, 1});
  set("stabilizer.0.bias", {2}, {0, 0});
  std::vector<float> s2(12, 0.f), s2b(6, 0.f);
  for (int i = 0; i < 6; ++i) {
    s2[2 * i] = static_cast<float>(i + 1);  // output i = (i + 1) relu(h2[0]) + 0.5 relu(h2[1]) + i
    s2[2 * i + 1] = 0.5f;
    s2b[i] = static_cast<float>(i);
  }
  set("stabilizer.2.weight", {6, 2}, s2);
  set("stabilizer.2.bias", {6}, s2b);
  set("joint_rotation_decoder.0.weight", {2, 2}, {-1, 0, 0, -1});
  set("joint_rotation_decoder.0.bias", {2}, {0, 0});
  std::vector<float> d2(252, 0.f), d2b(126, 0.f);
  for (int i = 0; i < 126; ++i) d2[2 * i + (i % 2)] = 1.f;  // output 6+i = relu(-h2[i % 2])
  set("joint_rotation_decoder.2.weight", {126, 2}, d2);
  set("joint_rotation_decoder.2.bias", {126}, d2b);
  const std::string path = TempPath("tiny.safetensors");
  WriteTensors(path, t, ConfigJson(c));

  // Frames (1, 0), (0, 0), (3, 1): mean (4/3, 1/3); x_T + mean = (13/3, 4/3), centred +-1.5.
  const float window[] = {1, 0, 0, 0, 3, 1};
  const double a = 1.5 / std::sqrt(2.25 + 1e-5);  // LN1: (a, -a)
  const double b = a / std::sqrt(a * a + 1e-5);   // LN2 of (a, -a): (b, -b)
  for (kernels::Isa isa : Isas()) {
    PoseNetwork net = LoadWith(path, isa);
    float out[132];
    net.Forward(window, 3, out);
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(out[i], (i + 1) * b + i, 1e-5) << kernels::IsaName(isa);
    for (int i = 0; i < 126; ++i) EXPECT_NEAR(out[6 + i], i % 2 ? b : 0.0, 1e-5) << i;
    // One frame (3, 1): x + x = (6, 2), centred +-2.
    const double a1 = 2 / std::sqrt(4 + 1e-5), b1 = a1 / std::sqrt(a1 * a1 + 1e-5);
    net.Forward(window + 4, 1, out);
    EXPECT_NEAR(out[0], b1, 1e-5);
    EXPECT_NEAR(out[7], b1, 1e-5);
    EXPECT_NEAR(out[6], 0.0, 1e-6);
  }
}

TEST(NetworkNumerics, ForwardMatchesReference) {
  for (const Variant variant : {Variant::kPaper, Variant::kStreaming}) {
    const NetworkConfig c = OddConfig(variant);
    const Tensors t = RandomTensors(c, 11);
    const std::string path = TempPath(std::string("ref_") + VariantName(variant) + ".safetensors");
    WriteTensors(path, t, ConfigJson(c));
    const Reference ref(c, t);
    const Reference::Rows x = RandomFrames(c.window, c.input_dim, 12);
    for (kernels::Isa isa : Isas()) {
      PoseNetwork net = LoadWith(path, isa);
      EXPECT_EQ(net.isa(), isa);
      EXPECT_EQ(net.config().variant, variant);
      for (int T = 1; T <= c.window; ++T) {
        const Reference::Rows win(x.begin(), x.begin() + T);
        const std::vector<float> in = Flat(win, 0, win.size());
        float out[132];
        net.Forward(in.data(), T, out);
        EXPECT_LT(MaxDiff(out, ref.Forward(win)), 2e-5)
            << VariantName(variant) << " " << kernels::IsaName(isa) << " T=" << T;
      }
    }
  }
}

TEST(NetworkNumerics, ForwardChecksItsArguments) {
  const NetworkConfig c = OddConfig(Variant::kPaper);
  const std::string path = TempPath("args.safetensors");
  WriteTensors(path, RandomTensors(c, 13), ConfigJson(c));
  PoseNetwork net = PoseNetwork::Load(path);
  std::vector<float> in(static_cast<std::size_t>((c.window + 1) * c.input_dim));
  float out[132];
  EXPECT_THROW(net.Forward(in.data(), 0, out), Error);
  EXPECT_THROW(net.Forward(in.data(), c.window + 1, out), Error);
  EXPECT_THROW(net.NewStream(StreamMode::kLayerCache), Error);  // paper model: not causal
  EXPECT_EQ(net.ParameterCount(),
            7 * 24 + 24 +
                2 * (3 * 24 * 24 + 3 * 24 + 24 * 24 + 24 + 40 * 24 + 40 + 24 * 40 + 24 + 4 * 24) +
                20 * 24 + 20 + 6 * 20 + 6 + 12 * 24 + 12 + 126 * 12 + 126);
}

TEST(NetworkStream, ExactWindowEqualsForward) {
  for (const Variant variant : {Variant::kPaper, Variant::kStreaming}) {
    const NetworkConfig c = OddConfig(variant);
    const std::string path =
        TempPath(std::string("stream_") + VariantName(variant) + ".safetensors");
    WriteTensors(path, RandomTensors(c, 21), ConfigJson(c));
    const Reference::Rows x = RandomFrames(3 * c.window + 2, c.input_dim, 22);
    for (kernels::Isa isa : Isas()) {
      PoseNetwork net = LoadWith(path, isa);
      PoseNetwork copy = net;  // shares the weights
      PoseNetwork::Stream s = net.NewStream(StreamMode::kExactWindow);
      EXPECT_EQ(s.mode(), StreamMode::kExactWindow);
      for (int pass = 0; pass < 2; ++pass) {
        for (int t = 0; t < static_cast<int>(x.size()); ++t) {
          const std::vector<float> f = Flat(x, t, t + 1);
          float got[132], want[132];
          s.Push(f.data(), got);
          const int T = std::min(t + 1, c.window);
          const std::vector<float> win = Flat(x, t + 1 - T, t + 1);
          copy.Forward(win.data(), T, want);
          double m = 0;
          for (int i = 0; i < 132; ++i) m = std::max(m, double(std::abs(got[i] - want[i])));
          EXPECT_LT(m, 1e-5) << VariantName(variant) << " t=" << t;
        }
        EXPECT_EQ(s.frames(), static_cast<long long>(x.size()));
        s.Reset();
      }
    }
  }
}

TEST(NetworkStream, LayerCacheIsSlidingWindowAttention) {
  const NetworkConfig c = OddConfig(Variant::kStreaming);
  const Tensors t = RandomTensors(c, 31);
  const std::string path = TempPath("cache.safetensors");
  WriteTensors(path, t, ConfigJson(c));
  const Reference ref(c, t);
  const Reference::Rows x = RandomFrames(4 * c.window, c.input_dim, 32);
  const int W = c.window;
  // Every layer: frame i sees frames i - W + 1 .. i.
  const Reference::Rows want = ref.Run(x, [W](int i, int j) { return j <= i && j > i - W; });
  for (kernels::Isa isa : Isas()) {
    PoseNetwork net = LoadWith(path, isa);
    PoseNetwork::Stream s = net.NewStream();
    EXPECT_EQ(s.mode(), StreamMode::kLayerCache);
    for (int f = 0; f < static_cast<int>(x.size()); ++f) {
      const std::vector<float> in = Flat(x, f, f + 1);
      float got[132];
      s.Push(in.data(), got);
      EXPECT_LT(MaxDiff(got, want[f]), 2e-5) << kernels::IsaName(isa) << " frame " << f;
      if (f < W) {  // while the window grows: the same as Forward on frames 0..f
        const std::vector<float> win = Flat(x, 0, f + 1);
        float fw[132];
        net.Forward(win.data(), f + 1, fw);
        double m = 0;
        for (int i = 0; i < 132; ++i) m = std::max(m, double(std::abs(got[i] - fw[i])));
        EXPECT_LT(m, 1e-5) << f;
      }
    }
  }
}

// ---- kernels ----

TEST(NetworkKernels, Avx512MatchesPortable) {
  if (kernels::BestIsa() != kernels::Isa::kAvx512) GTEST_SKIP() << "no AVX-512 on this CPU";
  std::mt19937 rng(41);
  std::normal_distribution<float> g(0.f, 1.f);
  auto rnd = [&](std::size_t n) {
    std::vector<float> v(n);
    for (float& e : v) e = g(rng);
    return v;
  };
  for (int m : {1, 2, 3, 8, 9, 17, 40})
    for (int n : {1, 6, 16, 33, 64, 70, 126})
      for (int k : {1, 5, 16, 37}) {
        const auto w = rnd(static_cast<std::size_t>(n * k)), b = rnd(n);
        const auto a = rnd(static_cast<std::size_t>(m * (k + 3)));
        const auto r = rnd(static_cast<std::size_t>(m * (n + 2)));
        kernels::PackedLinear p0, p1;
        p0.Pack(w.data(), b.data(), n, k, kernels::Isa::kPortable);
        p1.Pack(w.data(), b.data(), n, k, kernels::Isa::kAvx512);
        for (int mode = 0; mode < 3; ++mode) {
          const int ldc = n + 2;
          std::vector<float> c0(static_cast<std::size_t>(m * ldc), -7.f), c1 = c0;
          const float* rr = mode == 1 ? r.data() : nullptr;
          kernels::Linear(a.data(), k + 3, m, p0, c0.data(), ldc, rr, n + 2, mode == 2);
          kernels::Linear(a.data(), k + 3, m, p1, c1.data(), ldc, rr, n + 2, mode == 2);
          for (std::size_t i = 0; i < c0.size(); ++i)
            ASSERT_NEAR(c0[i], c1[i], 1e-4f * (1 + std::abs(c0[i])))
                << m << "x" << n << "x" << k << " mode " << mode << " at " << i;
        }
      }
  for (int tk : {1, 7, 16, 40, 65})
    for (int hd : {1, 8, 32, 70})
      for (int causal : {-1, 0, 3}) {
        const int heads = 2, D = heads * hd, tq = std::min(tk, 5);
        const auto q = rnd(static_cast<std::size_t>(tq * D)),
                   kv = rnd(static_cast<std::size_t>(tk * 2 * D));
        std::vector<float> o0(static_cast<std::size_t>(tq * D)), o1 = o0;
        kernels::AlignedFloats scratch(kernels::AttentionScratchFloats(tk, hd));
        kernels::Attention(kernels::Isa::kPortable, q.data(), D, tq, kv.data(), 2 * D,
                           kv.data() + D, 2 * D, tk, heads, hd, causal, o0.data(), D,
                           scratch.data());
        kernels::Attention(kernels::Isa::kAvx512, q.data(), D, tq, kv.data(), 2 * D, kv.data() + D,
                           2 * D, tk, heads, hd, causal, o1.data(), D, scratch.data());
        for (std::size_t i = 0; i < o0.size(); ++i)
          ASSERT_NEAR(o0[i], o1[i], 1e-5f) << tk << " " << hd << " " << causal << " at " << i;
      }
  for (int d : {1, 15, 24, 256}) {
    auto x0 = rnd(static_cast<std::size_t>(3 * d)), x1 = x0;
    const auto gm = rnd(d), bt = rnd(d);
    kernels::LayerNorm(kernels::Isa::kPortable, x0.data(), d, 3, d, gm.data(), bt.data(), 1e-5f);
    kernels::LayerNorm(kernels::Isa::kAvx512, x1.data(), d, 3, d, gm.data(), bt.data(), 1e-5f);
    for (std::size_t i = 0; i < x0.size(); ++i) ASSERT_NEAR(x0[i], x1[i], 1e-5f) << d;
  }
}

}  // namespace
}  // namespace ap
