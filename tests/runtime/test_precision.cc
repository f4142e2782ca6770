// The reduced precisions and the batched streams of the runtime network: bf16 and int8 products
// against an exact emulation of their arithmetic and against float32, the AVX-512 kernels
// against the portable ones bit for bit, rows independent of batching, the precision chosen
// from LoadOptions and the weights' metadata, and StreamBatch against streams pushed one by one
// while streams join, leave and reset.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <random>
#include <vector>

#include "../file_fixtures.h"
#include "core/error.h"
#include "network_fixture.h"
#include "runtime/kernels.h"
#include "runtime/network.h"

namespace ap {
namespace {

using kernels::Isa;
using kernels::Precision;

std::vector<float> Random(std::size_t n, std::uint32_t seed, float scale = 1.f) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, scale);
  std::vector<float> v(n);
  for (float& x : v) x = g(rng);
  return v;
}

float Bf16(float x) {  // round to nearest even, as the kernels do
  std::uint32_t u = 0;
  std::memcpy(&u, &x, 4);
  u += 0x7fffu + ((u >> 16) & 1u);
  u &= 0xffff0000u;
  std::memcpy(&x, &u, 4);
  return x;
}

// The exact result of a product at `p` (float32: in double), from its definition in kernels.h.
std::vector<double> Emulate(Precision p, const std::vector<float>& a, int m, int k,
                            const std::vector<float>& w, const std::vector<float>& b, int n) {
  std::vector<double> y(static_cast<std::size_t>(m * n));
  std::vector<double> ws(n, 1.0);
  std::vector<double> wq(w.begin(), w.end());
  if (p == Precision::kBF16)
    for (double& x : wq) x = Bf16(static_cast<float>(x));
  if (p == Precision::kInt8)
    for (int j = 0; j < n; ++j) {
      float amax = 0;
      for (int l = 0; l < k; ++l) amax = std::max(amax, std::abs(w[j * k + l]));
      ws[j] = amax / 127.f;
      for (int l = 0; l < k; ++l)
        wq[j * k + l] = std::clamp(std::nearbyint(w[j * k + l] * (127.f / amax)), -127.f, 127.f);
    }
  for (int i = 0; i < m; ++i) {
    std::vector<double> aq(a.begin() + i * k, a.begin() + (i + 1) * k);
    double as = 1.0;
    if (p == Precision::kBF16)
      for (double& x : aq) x = Bf16(static_cast<float>(x));
    if (p == Precision::kInt8) {
      float amax = 0;
      for (int l = 0; l < k; ++l) amax = std::max(amax, std::abs(a[i * k + l]));
      as = amax / 127.f;
      for (int l = 0; l < k; ++l)
        aq[l] = std::clamp(std::nearbyint(a[i * k + l] * (127.f / amax)), -127.f, 127.f);
    }
    for (int j = 0; j < n; ++j) {
      double acc = 0;
      for (int l = 0; l < k; ++l) acc += aq[l] * wq[j * k + l];
      y[i * n + j] = acc * as * ws[j] + b[j];
    }
  }
  return y;
}

std::vector<Isa> IsasFor(Precision p) {
  std::vector<Isa> v = {Isa::kPortable};
  if (kernels::BestIsa() == Isa::kAvx512 && kernels::HasFastPrecision(p)) v.push_back(Isa::kAvx512);
  return v;
}

TEST(Precision, NamesParse) {
  for (Precision p : {Precision::kF32, Precision::kBF16, Precision::kInt8}) {
    Precision q = Precision::kF32;
    ASSERT_TRUE(kernels::ParsePrecision(kernels::PrecisionName(p), &q));
    EXPECT_EQ(q, p);
  }
  Precision q = Precision::kF32;
  EXPECT_FALSE(kernels::ParsePrecision("fp16", &q));
  EXPECT_FALSE(kernels::ParsePrecision("", &q));
}

// Every precision and implementation computes what kernels.h defines: bf16 within float32
// summation rounding of the exact emulation, int8 exactly up to the float32 epilogue.
TEST(Precision, ProductsComputeTheirDefinition) {
  for (Precision p : {Precision::kF32, Precision::kBF16, Precision::kInt8})
    for (Isa isa : IsasFor(p))
      for (int m : {1, 2, 3, 9, 17})
        for (int n : {1, 6, 16, 33, 70})
          for (int k : {1, 3, 5, 16, 37, 256}) {
            const auto w = Random(static_cast<std::size_t>(n * k), 1 + n + k, 0.2f);
            const auto b = Random(n, 2);
            const auto a = Random(static_cast<std::size_t>(m * k), 3 + m);
            kernels::PackedLinear pk;
            pk.Pack(w.data(), b.data(), n, k, isa, p);
            ASSERT_EQ(pk.precision(), p);
            ASSERT_EQ(pk.isa(), isa);
            std::vector<float> c(static_cast<std::size_t>(m * n));
            kernels::Linear(a.data(), k, m, pk, c.data(), n, nullptr, 0, false);
            const std::vector<double> want = Emulate(p, a, m, k, w, b, n);
            for (std::size_t i = 0; i < c.size(); ++i)
              ASSERT_NEAR(c[i], want[i], 2e-5 * std::sqrt(k) * (1 + std::abs(want[i])))
                  << kernels::PrecisionName(p) << "/" << kernels::IsaName(isa) << " " << m << "x"
                  << n << "x" << k << " at " << i;
          }
}

// The reduced precisions approximate float32 as their bits allow (relative to the products'
// scale): bf16 to about 2^-8, int8 to about 2^-6 on random normal data.
TEST(Precision, ReducedPrecisionsApproximateFloat32) {
  const int m = 8, n = 64, k = 256;
  const auto w = Random(n * k, 5, 0.1f), b = Random(n, 6), a = Random(m * k, 7);
  const std::vector<double> f32 = Emulate(Precision::kF32, a, m, k, w, b, n);
  double scale = 0;
  for (double y : f32) scale = std::max(scale, std::abs(y));
  for (auto [p, tol] : {std::pair{Precision::kBF16, 0.01}, std::pair{Precision::kInt8, 0.03}}) {
    kernels::PackedLinear pk;
    pk.Pack(w.data(), b.data(), n, k, kernels::DefaultIsa(), p);
    std::vector<float> c(m * n);
    kernels::Linear(a.data(), k, m, pk, c.data(), n, nullptr, 0, false);
    double worst = 0;
    for (std::size_t i = 0; i < c.size(); ++i) worst = std::max(worst, std::abs(c[i] - f32[i]));
    EXPECT_LT(worst / scale, tol) << kernels::PrecisionName(p);
    EXPECT_GT(worst, 0) << kernels::PrecisionName(p) << " computed float32";
  }
}

// The AVX-512 bf16 and int8 kernels give the portable loops' bits; every path gives each row the
// same bits alone as in a batch, with the residual and ReLU epilogues.
TEST(Precision, RowsAreIndependentAndPathsAgreeBitForBit) {
  const int n = 70, k = 37, m = 19;
  const auto w = Random(n * k, 8, 0.3f), b = Random(n, 9), a = Random(m * k, 10);
  const auto r = Random(m * n, 11);
  for (Precision p : {Precision::kF32, Precision::kBF16, Precision::kInt8})
    for (int mode = 0; mode < 3; ++mode) {
      const float* rr = mode == 1 ? r.data() : nullptr;
      std::vector<std::vector<float>> by_isa;
      for (Isa isa : IsasFor(p)) {
        kernels::PackedLinear pk;
        pk.Pack(w.data(), b.data(), n, k, isa, p);
        std::vector<float> all(m * n), one(m * n);
        kernels::Linear(a.data(), k, m, pk, all.data(), n, rr, n, mode == 2);
        for (int i = 0; i < m; ++i)
          kernels::Linear(a.data() + i * k, k, 1, pk, one.data() + i * n, n,
                          rr ? rr + i * n : nullptr, n, mode == 2);
        const bool exact = isa == Isa::kAvx512 || p != Precision::kF32;
        for (int i = 0; i < m * n; ++i) {
          if (exact) {
            ASSERT_EQ(all[i], one[i]) << kernels::PrecisionName(p) << " mode " << mode << " " << i;
          } else {
            ASSERT_NEAR(all[i], one[i], 1e-5f * (1 + std::abs(one[i])));
          }
        }
        by_isa.push_back(all);
      }
      if (p != Precision::kF32 && by_isa.size() == 2) {
        for (int i = 0; i < m * n; ++i) {
          ASSERT_EQ(by_isa[0][i], by_isa[1][i]) << kernels::PrecisionName(p) << " mode " << mode;
        }
      }
    }
}

TEST(Precision, Int8KeepsFloat32WhereAnInt32SumCouldOverflow) {
  const int k = kernels::PackedLinear::kMaxInt8K + 1;
  const auto w = Random(k, 12), b = Random(1, 13);
  kernels::PackedLinear pk;
  pk.Pack(w.data(), b.data(), 1, k, kernels::DefaultIsa(), Precision::kInt8);
  EXPECT_EQ(pk.precision(), Precision::kF32);
}

NetworkConfig SmallConfig(Variant variant) {
  return test::WithArch<NetworkConfig>(test::SmallArch(variant));
}

TEST(Precision, ChosenByOptionsOrTheWeightsMetadata) {
  const NetworkConfig c = SmallConfig(Variant::kStreaming);
  const test::TempDir dir("ap_test_precision");
  const std::string path = dir / "meta.safetensors";
  WriteTensors(path, RandomTensors(c, 21), ConfigJson(c));
  EXPECT_EQ(PoseNetwork::Load(path).precision(), Precision::kF32);
  LoadOptions o;
  o.precision = Precision::kInt8;
  EXPECT_EQ(PoseNetwork::Load(path, o).precision(), Precision::kInt8);
  // A file's stated precision (the one its accuracy was checked at) is the default; the
  // self-check still passes, since it runs in float32.
  RewriteWeights(path, path + ".bf16", {{kPrecisionKey, "bf16"}});
  EXPECT_EQ(PoseNetwork::Load(path + ".bf16").precision(), Precision::kBF16);
  o.precision = Precision::kF32;
  EXPECT_EQ(PoseNetwork::Load(path + ".bf16", o).precision(), Precision::kF32);
  RewriteWeights(path, path + ".bad", {{kPrecisionKey, "fp8"}});
  const std::string e = ErrorOf([&] { PoseNetwork::Load(path + ".bad"); });
  EXPECT_NE(e.find("metadata 'precision' = 'fp8' is not f32, bf16 or int8"), std::string::npos)
      << e;
  EXPECT_NE(e.find(path + ".bad"), std::string::npos) << e;
}

// The whole network at each precision stays near its float32 outputs (random weights; the
// shipped model on a real take is checked in tests/offline/test_precision_take.cc).
TEST(Precision, NetworkOutputsNearFloat32) {
  for (const Variant variant : {Variant::kPaper, Variant::kStreaming}) {
    const NetworkConfig c = SmallConfig(variant);
    const test::TempDir dir("ap_test_precision");
    const std::string path = dir / (std::string(VariantName(variant)) + ".safetensors");
    WriteTensors(path, RandomTensors(c, 22), ConfigJson(c));
    const auto x = Random(static_cast<std::size_t>(c.window * c.input_dim), 23, 0.5f);
    std::vector<float> ref(132), got(132);
    PoseNetwork f32 = PoseNetwork::Load(path);
    f32.Forward(x.data(), c.window, ref.data());
    for (auto [p, tol] : {std::pair{Precision::kBF16, 0.05}, std::pair{Precision::kInt8, 0.1}}) {
      LoadOptions o;
      o.precision = p;
      PoseNetwork net = PoseNetwork::Load(path, o);
      net.Forward(x.data(), c.window, got.data());
      double worst = 0;
      for (int i = 0; i < 132; ++i) worst = std::max(worst, double(std::abs(got[i] - ref[i])));
      EXPECT_LT(worst, tol) << VariantName(variant) << " " << kernels::PrecisionName(p);
      EXPECT_GT(worst, 0) << VariantName(variant) << " " << kernels::PrecisionName(p);
    }
  }
}

// StreamBatch gives each stream what Push alone gives it, while streams join late, skip
// frames, reset and leave, for every variant (the non-cached ones go one by one) and precision.
TEST(StreamBatch, EqualsStreamsPushedOneByOne) {
  for (const Variant variant : {Variant::kStreaming, Variant::kPaper, Variant::kGru})
    for (Precision p : {Precision::kF32, Precision::kBF16, Precision::kInt8}) {
      NetworkConfig c = SmallConfig(variant);
      const test::TempDir dir("ap_test_precision");
      const std::string path =
          dir / (std::string("batch_") + VariantName(variant) + ".safetensors");
      Tensors t = RandomTensors(c, 24);
      if (variant == Variant::kGru) {
        for (auto it = t.begin(); it != t.end();)
          it = it->first.rfind("transformer_encoder", 0) == 0 ? t.erase(it) : std::next(it);
        std::mt19937 rng(25);
        std::normal_distribution<float> g(0.f, 0.2f);
        for (int l = 0; l < c.layers; ++l)
          for (const char* n : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"}) {
            const bool weight = n[0] == 'w';
            std::vector<std::int64_t> shape = {3 * c.d_model};
            if (weight) shape.push_back(c.d_model);
            std::vector<float> v(
                static_cast<std::size_t>(weight ? 3 * c.d_model * c.d_model : 3 * c.d_model));
            for (float& e : v) e = g(rng);
            t["gru." + std::string(n) + "_l" + std::to_string(l)] = {shape, v};
          }
      }
      WriteTensors(path, t, ConfigJson(c));
      LoadOptions o;
      o.precision = p;
      const PoseNetwork net = PoseNetwork::Load(path, o);
      const int users = 5, frames = 3 * c.window;
      std::vector<PoseNetwork::Stream> alone, together;
      for (int u = 0; u < users; ++u) {
        alone.push_back(net.NewStream());
        together.push_back(net.NewStream());
      }
      PoseNetwork::StreamBatch batch(net, users);
      const auto x = Random(static_cast<std::size_t>(users * frames * c.input_dim), 26, 0.5f);
      for (int f = 0; f < frames; ++f) {
        std::vector<PoseNetwork::Stream*> s;
        std::vector<const float*> in;
        std::vector<std::vector<float>> out_alone, out_together;
        for (int u = 0; u < users; ++u) {
          // User u joins at frame u, skips every (u + 2)-th frame, user 3 resets at frame 9.
          if (f < u || f % (u + 2) == 1) continue;
          if (u == 3 && f == 9) {
            alone[u].Reset();
            together[u].Reset();
          }
          const float* row = x.data() + (u * frames + f) * c.input_dim;
          out_alone.emplace_back(132);
          alone[u].Push(row, out_alone.back().data());
          s.push_back(&together[u]);
          in.push_back(row);
        }
        out_together.assign(s.size(), std::vector<float>(132));
        std::vector<float*> out;
        for (auto& o2 : out_together) out.push_back(o2.data());
        batch.Push(s.data(), in.data(), out.data(), static_cast<int>(s.size()));
        const bool exact = kernels::DefaultIsa() == Isa::kAvx512 || p != Precision::kF32;
        for (std::size_t i = 0; i < s.size(); ++i)
          for (int k = 0; k < 132; ++k) {
            if (exact) {
              ASSERT_EQ(out_together[i][k], out_alone[i][k])
                  << VariantName(variant) << " " << kernels::PrecisionName(p) << " frame " << f;
            } else {
              ASSERT_NEAR(out_together[i][k], out_alone[i][k], 1e-5f);
            }
          }
      }
      for (int u = 0; u < users; ++u) EXPECT_EQ(together[u].frames(), alone[u].frames());
    }
}

TEST(StreamBatch, RefusesBadArgumentsAndPushesNothing) {
  const NetworkConfig c = SmallConfig(Variant::kStreaming);
  const test::TempDir dir("ap_test_precision");
  const std::string path = dir / "batch_bad.safetensors";
  WriteTensors(path, RandomTensors(c, 27), ConfigJson(c));
  const PoseNetwork net = PoseNetwork::Load(path), other = PoseNetwork::Load(path);
  PoseNetwork::Stream a = net.NewStream(), b = other.NewStream();
  PoseNetwork::StreamBatch batch(net, 2);
  const std::vector<float> x(c.input_dim, 0.1f);
  std::vector<float> o1(132), o2(132);
  const float* in[2] = {x.data(), x.data()};
  float* out[2] = {o1.data(), o2.data()};
  PoseNetwork::Stream* twice[2] = {&a, &a};
  EXPECT_NE(ErrorOf([&] { batch.Push(twice, in, out, 2); }).find("also at index 0"),
            std::string::npos);
  PoseNetwork::Stream* foreign[2] = {&a, &b};
  EXPECT_NE(ErrorOf([&] { batch.Push(foreign, in, out, 2); }).find("another network"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { batch.Push(twice, in, out, 3); }).find("takes 0..2"), std::string::npos);
  PoseNetwork::Stream* none[2] = {&a, nullptr};
  EXPECT_NE(ErrorOf([&] { batch.Push(none, in, out, 2); }).find("null stream"), std::string::npos);
  EXPECT_EQ(a.frames(), 0);  // nothing was pushed
  EXPECT_NE(ErrorOf([&] { PoseNetwork::StreamBatch(net, 0); }).find("max_streams"),
            std::string::npos);
}

}  // namespace
}  // namespace ap
