// One query's attention over a stream's layer cache (kernels::CachedAttention): the AVX-512
// kernel against the portable loops, for widths and key counts that fill whole 16-key blocks,
// one key, part of a block, and heads narrower than a vector; and against a direct softmax.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "runtime/kernels.h"

namespace ap::kernels {
namespace {

struct Case {
  int heads, head_dim, visible;
};

// A cache of `tk` keys (transposed: key j of column c at c * ldkt + j, zero past tk) and values.
struct Cache {
  int ldkt = 0, width = 0;
  AlignedFloats q, kt, v;
};

Cache MakeCache(const Case& c, int window, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.f, 1.f);
  Cache k;
  k.width = c.heads * c.head_dim;
  k.ldkt = (window + 15) / 16 * 16;
  const std::size_t D = static_cast<std::size_t>(k.width), L = static_cast<std::size_t>(k.ldkt);
  k.q.Resize(D);
  k.kt.Resize(D * L);
  k.v.Resize(static_cast<std::size_t>(window) * D);
  for (std::size_t d = 0; d < D; ++d) k.q.data()[d] = 2.f * n(rng);
  for (std::size_t d = 0; d < D; ++d)
    for (int j = 0; j < c.visible; ++j) k.kt.data()[d * L + static_cast<std::size_t>(j)] = n(rng);
  for (std::size_t i = 0; i < static_cast<std::size_t>(window) * D; ++i) k.v.data()[i] = n(rng);
  return k;
}

std::vector<float> Attend(Isa isa, const Case& c, const Cache& k) {
  std::vector<float> o(static_cast<std::size_t>(k.width));
  AlignedFloats scratch(CachedAttentionScratchFloats(k.ldkt, c.head_dim));
  CachedAttention(isa, k.q.data(), k.kt.data(), k.ldkt, k.v.data(), k.width, c.visible, c.heads,
                  c.head_dim, o.data(), scratch.data());
  return o;
}

// softmax(q . k_j / sqrt(hd)) v_j per head, in double, straight from the definition.
std::vector<double> Direct(const Case& c, const Cache& k) {
  std::vector<double> o(static_cast<std::size_t>(k.width), 0.0);
  for (int h = 0; h < c.heads; ++h) {
    std::vector<double> s(static_cast<std::size_t>(c.visible));
    double mx = -1e300, sum = 0;
    for (int j = 0; j < c.visible; ++j) {
      double dot = 0;
      for (int d = 0; d < c.head_dim; ++d) {
        const int col = h * c.head_dim + d;
        dot += static_cast<double>(k.q.data()[col]) * k.kt.data()[col * k.ldkt + j];
      }
      s[static_cast<std::size_t>(j)] = dot / std::sqrt(static_cast<double>(c.head_dim));
      mx = std::max(mx, s[static_cast<std::size_t>(j)]);
    }
    for (double& x : s) sum += (x = std::exp(x - mx));
    for (int j = 0; j < c.visible; ++j)
      for (int d = 0; d < c.head_dim; ++d) {
        const int col = h * c.head_dim + d;
        o[static_cast<std::size_t>(col)] +=
            s[static_cast<std::size_t>(j)] / sum * k.v.data()[j * k.width + col];
      }
  }
  return o;
}

const Case kCases[] = {{8, 32, 40}, {8, 32, 1}, {8, 32, 17}, {3, 8, 40}, {1, 64, 33}, {2, 24, 5}};

TEST(CachedAttention, PortableIsTheSoftmaxOfTheDefinition) {
  for (const Case& c : kCases) {
    const Cache k = MakeCache(c, 40, 7);
    const auto got = Attend(Isa::kPortable, c, k);
    const auto want = Direct(c, k);
    for (std::size_t i = 0; i < got.size(); ++i)
      ASSERT_NEAR(got[i], want[i], 1e-5) << c.heads << "x" << c.head_dim << " column " << i;
  }
}

TEST(CachedAttention, Avx512MatchesThePortableLoops) {
  if (BestIsa() != Isa::kAvx512) GTEST_SKIP() << "no AVX-512 on this CPU";
  for (const Case& c : kCases) {
    const Cache k = MakeCache(c, 40, 11);
    const auto a = Attend(Isa::kAvx512, c, k), p = Attend(Isa::kPortable, c, k);
    for (std::size_t i = 0; i < a.size(); ++i)
      ASSERT_NEAR(a[i], p[i], 1e-5) << c.heads << "x" << c.head_dim << " visible " << c.visible;
  }
}

}  // namespace
}  // namespace ap::kernels
