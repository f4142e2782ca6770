// Runtime network kernels; see kernels.h. The AVX-512 functions carry their own target
// attribute, so this file builds with the project's default flags and runs everywhere; they are
// only called when BestIsa() found AVX-512 at run time.
#include "runtime/kernels.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <vector>

#include "core/error.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define AP_HAVE_AVX512_KERNELS 1
// GCC 12 warns, from inside the intrinsics (their undefined pass-through operands), that a value
// "is used uninitialized" wherever they are inlined; the warning is about the header's own code.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#define AP_AVX512 __attribute__((target("avx512f,avx512vl,avx512dq,avx2,fma")))
#define AP_AVX512_BF16 \
  __attribute__((target("avx512f,avx512vl,avx512dq,avx512bw,avx512bf16,avx2,fma")))
#define AP_AVX512_VNNI \
  __attribute__((target("avx512f,avx512vl,avx512dq,avx512bw,avx512vnni,avx2,fma")))
#else
#define AP_HAVE_AVX512_KERNELS 0
#endif
#if defined(__wasm_simd128__)
#define AP_HAVE_SIMD128_KERNELS 1
#include <wasm_simd128.h>
#else
#define AP_HAVE_SIMD128_KERNELS 0
#endif

namespace ap {
namespace kernels {

namespace {

bool CpuHasAvx512() {
#if AP_HAVE_AVX512_KERNELS
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
         __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

bool CpuHas(Precision p) {
#if AP_HAVE_SIMD128_KERNELS
  (void)p;
  return true;  // every precision has SIMD128 kernels
#elif AP_HAVE_AVX512_KERNELS
  if (!CpuHasAvx512()) return false;
  if (p == Precision::kBF16)
    return __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512bf16");
  if (p == Precision::kInt8)
    return __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vnni");
  return true;
#else
  (void)p;
  return false;
#endif
}

Isa& DefaultIsaRef() {
  static Isa isa = BestIsa();
  return isa;
}

constexpr int kP = PackedLinear::kPanel;

int RoundUp(int x, int m) { return (x + m - 1) / m * m; }

// ---------------------------------------------------------------------------------------------
// Portable implementation: Eigen products, plain loops.

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstMap = Eigen::Map<const RowMat, 0, Eigen::OuterStride<>>;
using MutMap = Eigen::Map<RowMat, 0, Eigen::OuterStride<>>;

void LinearPortable(const float* a, int lda, int m, const PackedLinear& w, float* c, int ldc,
                    const float* r, int ldr, bool relu) {
  const int n = w.n(), k = w.k();
  ConstMap A(a, m, k, Eigen::OuterStride<>(lda));
  ConstMap W(w.w(), n, k, Eigen::OuterStride<>(k));
  MutMap C(c, m, n, Eigen::OuterStride<>(ldc));
  if (r && r != c) {
    C = ConstMap(r, m, n, Eigen::OuterStride<>(ldr));
    C.noalias() += A * W.transpose();
  } else if (r) {
    C.noalias() += A * W.transpose();
  } else {
    C.noalias() = A * W.transpose();
  }
  Eigen::Map<const Eigen::RowVectorXf> b(w.bias(), n);
  C.rowwise() += b;
  if (relu) C = C.cwiseMax(0.f);
}

void AttentionPortable(const float* q, int ldq, int tq, const float* k, int ldk, const float* v,
                       int ldv, int tk, int heads, int hd, int causal_offset, float* o, int ldo,
                       float* scratch) {
  const float scale = 1.f / std::sqrt(static_cast<float>(hd));
  float* s = scratch;
  for (int h = 0; h < heads; ++h) {
    for (int i = 0; i < tq; ++i) {
      const int lim = causal_offset < 0 ? tk : std::min(tk, i + causal_offset + 1);
      const float* qi = q + i * ldq + h * hd;
      float mx = -std::numeric_limits<float>::infinity();
      for (int j = 0; j < lim; ++j) {
        const float* kj = k + j * ldk + h * hd;
        float acc = 0.f;
        for (int d = 0; d < hd; ++d) acc += qi[d] * scale * kj[d];
        s[j] = acc;
        mx = std::max(mx, acc);
      }
      float sum = 0.f;
      for (int j = 0; j < lim; ++j) {
        s[j] = std::exp(s[j] - mx);
        sum += s[j];
      }
      const float inv = 1.f / sum;
      float* oi = o + i * ldo + h * hd;
      for (int d = 0; d < hd; ++d) oi[d] = 0.f;
      for (int j = 0; j < lim; ++j) {
        const float p = s[j] * inv;
        const float* vj = v + j * ldv + h * hd;
        for (int d = 0; d < hd; ++d) oi[d] += p * vj[d];
      }
    }
  }
}

void CachedAttentionPortable(const float* q, const float* kt, int ldkt, const float* v, int ldv,
                             int tk, int heads, int hd, float* o, float* scratch) {
  const float scale = 1.f / std::sqrt(static_cast<float>(hd));
  float* s = scratch;
  for (int h = 0; h < heads; ++h) {
    const float* qh = q + h * hd;
    float mx = -std::numeric_limits<float>::infinity();
    for (int j = 0; j < tk; ++j) {
      float acc = 0.f;
      for (int d = 0; d < hd; ++d) acc += qh[d] * scale * kt[(h * hd + d) * ldkt + j];
      s[j] = acc;
      mx = std::max(mx, acc);
    }
    float sum = 0.f;
    for (int j = 0; j < tk; ++j) {
      s[j] = std::exp(s[j] - mx);
      sum += s[j];
    }
    const float inv = 1.f / sum;
    float* oh = o + h * hd;
    for (int d = 0; d < hd; ++d) oh[d] = 0.f;
    for (int j = 0; j < tk; ++j) {
      const float p = s[j] * inv;
      for (int d = 0; d < hd; ++d) oh[d] += p * v[j * ldv + h * hd + d];
    }
  }
}

void LayerNormPortable(float* x, int ld, int m, int d, const float* g, const float* b, float eps) {
  for (int i = 0; i < m; ++i) {
    float* xi = x + i * ld;
    float sum = 0.f;
    for (int j = 0; j < d; ++j) sum += xi[j];
    const float mean = sum / static_cast<float>(d);
    float var = 0.f;
    for (int j = 0; j < d; ++j) var += (xi[j] - mean) * (xi[j] - mean);
    const float inv = 1.f / std::sqrt(var / static_cast<float>(d) + eps);
    for (int j = 0; j < d; ++j) xi[j] = (xi[j] - mean) * inv * g[j] + b[j];
  }
}

// ---------------------------------------------------------------------------------------------
// Reduced precisions: conversions (one implementation for both paths, so the AVX-512 and the
// portable products see the same bits) and the portable products.

// Float to bfloat16, round to nearest even (NaN stays NaN).
std::uint16_t ToBf16(float x) {
  std::uint32_t u = 0;
  std::memcpy(&u, &x, sizeof u);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<std::uint16_t>((u >> 16) | 0x40u);
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<std::uint16_t>(u >> 16);
}

float FromBf16(std::uint32_t h) {
  const std::uint32_t u = h << 16;
  float f = 0;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

// Elements of k per 32-bit group: 2 bfloat16 or 4 int8.
int GroupOf(Precision p) { return p == Precision::kInt8 ? 4 : 2; }

// The per-thread buffer of converted activations: m rows of `groups` 32-bit words, and for
// int8 each row's scale.
struct ConvertedRows {
  std::vector<std::uint32_t> words;
  std::vector<float> scales;
};
ConvertedRows& ThreadRows() {
  thread_local ConvertedRows rows;
  return rows;
}

// One row of A as bfloat16 pairs, zero-padded to an even k.
void RowToBf16(const float* a, int k, std::uint32_t* out) {
  for (int l = 0; l < (k + 1) / 2; ++l) {
    const std::uint32_t lo = ToBf16(a[2 * l]);
    const std::uint32_t hi = 2 * l + 1 < k ? ToBf16(a[2 * l + 1]) : 0u;
    out[l] = lo | (hi << 16);
  }
}

// One row of A as unsigned bytes q + 128, q = round(x inv) in [-127, 127] (NaN: 0), padded with
// q = 0 to a multiple of 4. inv = 127 / max |x| (0 for a zero row).
void RowToInt8(const float* a, int k, float inv, std::uint8_t* out) {
  for (int l = 0; l < (k + 3) / 4 * 4; ++l) {
    float q = l < k ? std::nearbyint(a[l] * inv) : 0.f;
    if (!(q == q)) q = 0.f;
    out[l] = static_cast<std::uint8_t>(static_cast<int>(std::clamp(q, -127.f, 127.f)) + 128);
  }
}

float AbsMax(const float* a, int k) {
  float amax = 0.f;
  for (int l = 0; l < k; ++l) amax = std::max(amax, std::abs(a[l]));  // NaN: skipped
  return amax;
}

// The epilogue of one output element, as the AVX-512 kernels compute it.
inline float Finish(float y, const float* r, bool relu) {
  if (r) y = y + *r;
  return relu ? std::max(y, 0.f) : y;
}

void LinearBf16Portable(const std::uint32_t* a, int m, const PackedLinear& w, float* c, int ldc,
                        const float* r, int ldr, bool relu) {
  const int n = w.n(), g = (w.k() + 1) / 2;
  const std::size_t ps = static_cast<std::size_t>(g) * kP * 2;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      const std::uint16_t* b = w.w_bf16() + (j / kP) * ps + (j % kP) * 2;
      const std::uint32_t* ai = a + static_cast<std::size_t>(i) * g;
      float acc = 0.f;
      for (int l = 0; l < g; ++l) {  // vdpbf16ps: the odd product first, each rounded once
        acc = acc + FromBf16(ai[l] >> 16) * FromBf16(b[l * kP * 2 + 1]);
        acc = acc + FromBf16(ai[l] & 0xffffu) * FromBf16(b[l * kP * 2]);
      }
      c[i * ldc + j] = Finish(acc + w.bias()[j], r ? r + i * ldr + j : nullptr, relu);
    }
}

void LinearInt8Portable(const std::uint32_t* a, const float* ascale, int m, const PackedLinear& w,
                        float* c, int ldc, const float* r, int ldr, bool relu) {
  const int n = w.n(), g = (w.k() + 3) / 4;
  const std::size_t ps = static_cast<std::size_t>(g) * kP * 4;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      const std::int8_t* b = w.w_int8() + (j / kP) * ps + (j % kP) * 4;
      const auto* ai = reinterpret_cast<const std::uint8_t*>(a + static_cast<std::size_t>(i) * g);
      std::int32_t acc = 0;
      for (int l = 0; l < g; ++l)
        for (int e = 0; e < 4; ++e) acc += ai[4 * l + e] * b[l * kP * 4 + e];
      const float y = std::fma(static_cast<float>(acc - w.offsets()[j]), ascale[i] * w.scales()[j],
                               w.bias()[j]);
      c[i * ldc + j] = Finish(y, r ? r + i * ldr + j : nullptr, relu);
    }
}

// One product's operands, as the AVX-512 and SIMD128 kernels below read them: A's rows (float32, or
// 32-bit groups of converted activations with their scales), the panels from `panel` on, the
// epilogue's.
struct Block {
  const float* a;           // kF32: rows of floats, stride lda
  const std::uint32_t* aq;  // kBF16 / kInt8: rows of groups, stride lda
  const float* ascale;      // kInt8: the rows' scales
  int lda;
  const PackedLinear* w;
  int panel, kg;  // first panel; k (kF32) or groups of k
  float* c;
  int ldc;
  const float* r;
  int ldr;
  bool relu;
  int ncols;
};

// ---------------------------------------------------------------------------------------------
// AVX-512 implementation.

#if AP_HAVE_AVX512_KERNELS

AP_AVX512 inline __mmask16 TailMask(int valid) {
  return valid >= 16 ? static_cast<__mmask16>(0xFFFF)
                     : static_cast<__mmask16>((1u << std::max(valid, 0)) - 1u);
}

AP_AVX512 inline float HSum(__m512 v) { return _mm512_reduce_add_ps(v); }
AP_AVX512 inline float HMax(__m512 v) { return _mm512_reduce_max_ps(v); }

// The epilogue of a block of float32 sums: C = acc + bias (+ R), then ReLU; the first `ncols`
// of the NP panels' columns are stored; bias null: acc holds it already. Shared by every
// precision, inlined into each kernel.
template <int MR, int NP>
AP_AVX512 __attribute__((always_inline)) inline void StoreBlock(__m512 (&acc)[MR][NP],
                                                                const float* bias, float* c,
                                                                int ldc, const float* r, int ldr,
                                                                bool relu, int ncols) {
  const __m512 zero = _mm512_setzero_ps();
#pragma GCC unroll 4
  for (int p = 0; p < NP; ++p) {
    const int valid = ncols - p * kP;
    if (valid <= 0) break;
    const __mmask16 mask = TailMask(valid);
    const __m512 bb = bias ? _mm512_load_ps(bias + p * kP) : zero;
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      __m512 y = bias ? _mm512_add_ps(acc[i][p], bb) : acc[i][p];
      if (r) y = _mm512_add_ps(y, _mm512_maskz_loadu_ps(mask, r + i * ldr + p * kP));
      if (relu) y = _mm512_max_ps(y, zero);
      _mm512_mask_storeu_ps(c + i * ldc + p * kP, mask, y);
    }
  }
}

// C[0..MR, 0..16 NP) for NP consecutive panels, float32.
template <int MR, int NP>
AP_AVX512 void MicroF32(const Block& q) {
  const std::size_t ps = static_cast<std::size_t>(q.kg) * kP;
  const float* b = q.w->w() + q.panel * ps;
  const float* a = q.a;
  __m512 acc[MR][NP];
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_setzero_ps();
  for (int l = 0; l < q.kg; ++l) {
    __m512 bv[NP];
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) bv[p] = _mm512_load_ps(b + p * ps + l * kP);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const __m512 av = _mm512_set1_ps(a[i * q.lda + l]);
#pragma GCC unroll 4
      for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_fmadd_ps(av, bv[p], acc[i][p]);
    }
  }
  StoreBlock<MR, NP>(acc, q.w->bias() + q.panel * kP, q.c, q.ldc, q.r, q.ldr, q.relu, q.ncols);
}

// The same with bfloat16 pairs: vdpbf16ps adds both products of a pair to each float32 sum.
template <int MR, int NP>
AP_AVX512_BF16 void MicroBf16(const Block& q) {
  const std::size_t ps = static_cast<std::size_t>(q.kg) * kP * 2;
  const std::uint16_t* b = q.w->w_bf16() + q.panel * ps;
  __m512 acc[MR][NP];
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_setzero_ps();
  for (int l = 0; l < q.kg; ++l) {
    __m512bh bv[NP];
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) bv[p] = (__m512bh)_mm512_load_si512(b + p * ps + l * kP * 2);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const __m512bh av = (__m512bh)_mm512_set1_epi32(static_cast<int>(q.aq[i * q.lda + l]));
#pragma GCC unroll 4
      for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_dpbf16_ps(acc[i][p], av, bv[p]);
    }
  }
  StoreBlock<MR, NP>(acc, q.w->bias() + q.panel * kP, q.c, q.ldc, q.r, q.ldr, q.relu, q.ncols);
}

// The same with int8 quadruples: vpdpbusd adds four products (unsigned activation bytes times
// signed weights) to each int32 sum; the epilogue removes the activations' offset of 128 and
// scales by the row's and the column's scales, fused with the bias (one rounding, as the
// portable std::fma: the compiler may not contract it differently per block shape).
template <int MR, int NP>
AP_AVX512_VNNI void MicroInt8(const Block& q) {
  const std::size_t ps = static_cast<std::size_t>(q.kg) * kP * 4;
  const std::int8_t* b = q.w->w_int8() + q.panel * ps;
  __m512i acc[MR][NP];
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_setzero_si512();
  for (int l = 0; l < q.kg; ++l) {
    __m512i bv[NP];
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) bv[p] = _mm512_load_si512(b + p * ps + l * kP * 4);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const __m512i av = _mm512_set1_epi32(static_cast<int>(q.aq[i * q.lda + l]));
#pragma GCC unroll 4
      for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_dpbusd_epi32(acc[i][p], av, bv[p]);
    }
  }
  __m512 y[MR][NP];
#pragma GCC unroll 4
  for (int p = 0; p < NP; ++p) {
    const int col = (q.panel + p) * kP;
    const __m512i off = _mm512_load_si512(q.w->offsets() + col);
    const __m512 sw = _mm512_load_ps(q.w->scales() + col);
    const __m512 bb = _mm512_load_ps(q.w->bias() + col);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i)
      y[i][p] = _mm512_fmadd_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(acc[i][p], off)),
                                _mm512_mul_ps(_mm512_set1_ps(q.ascale[i]), sw), bb);
  }
  StoreBlock<MR, NP>(y, nullptr, q.c, q.ldc, q.r, q.ldr, q.relu, q.ncols);
}

// Runs Micro<MR, NP> for the block (MR rows, NP panels; MR NP <= 16 accumulators).
template <template <int, int> class Micro, int NP>
void RowsOf(int mr, const Block& q) {
#define AP_MICRO(MR)                                    \
  case MR:                                              \
    if constexpr (MR * NP <= 16) Micro<MR, NP>::Run(q); \
    break;
  switch (mr) {
    AP_MICRO(1)
    AP_MICRO(2)
    AP_MICRO(3)
    AP_MICRO(4)
    AP_MICRO(5)
    AP_MICRO(6)
    AP_MICRO(7)
    AP_MICRO(8)
    default:
      break;
  }
#undef AP_MICRO
}

template <int MR, int NP>
struct RunF32 {
  static void Run(const Block& q) { MicroF32<MR, NP>(q); }
};
template <int MR, int NP>
struct RunBf16 {
  static void Run(const Block& q) { MicroBf16<MR, NP>(q); }
};
template <int MR, int NP>
struct RunInt8 {
  static void Run(const Block& q) { MicroInt8<MR, NP>(q); }
};

// The blocking of every precision: panels in groups (four at once for one or two rows, which
// gives more independent sums; two otherwise), rows in blocks of up to 8. Each output element
// is summed over k in order by one accumulator, whatever the blocking.
template <template <int, int> class Micro, int kChunkRows>
void LinearAvx512(Block q, int m) {
  const PackedLinear& w = *q.w;
  const int n = w.n();
  const int panels = (n + kP - 1) / kP;
  const int group = m <= 2 ? 4 : 2;
  const int mr_max = m <= 2 ? 2 : 8;
  const float* a0 = q.a;
  const std::uint32_t* aq0 = q.aq;
  const float* as0 = q.ascale;
  float* c0 = q.c;
  const float* r0 = q.r;
  // int8 rows go in chunks of 16 (measured faster for 40 rows and more: a chunk's activations
  // stay in L1 while every panel passes); the other precisions take all rows at once.
  const int CH = kChunkRows > 0 ? kChunkRows : m;
  for (int chunk = 0; chunk < m; chunk += CH)
    for (int p = 0; p < panels;) {
      const int np = std::min(group, panels - p);
      const int np_run = np >= 4 ? 4 : np >= 2 ? 2 : 1;
      q.panel = p;
      q.ncols = std::min(n - p * kP, np_run * kP);
      for (int i0 = chunk; i0 < std::min(m, chunk + CH); i0 += mr_max) {
        const int mr = std::min(mr_max, std::min(m, chunk + CH) - i0);
        if (a0) q.a = a0 + i0 * q.lda;
        if (aq0) q.aq = aq0 + i0 * q.lda;
        if (as0) q.ascale = as0 + i0;
        q.c = c0 + i0 * q.ldc + p * kP;
        q.r = r0 ? r0 + i0 * q.ldr + p * kP : nullptr;
        if (np_run == 4)
          RowsOf<Micro, 4>(mr, q);
        else if (np_run == 2)
          RowsOf<Micro, 2>(mr, q);
        else
          RowsOf<Micro, 1>(mr, q);
      }
      p += np_run;
    }
}

// The conversions of activations, vectorised, bit for bit those of RowToBf16 / RowToInt8 /
// AbsMax (the same integer rounding of the float bits; cvtps2dq rounds to nearest even, as
// nearbyint in the default rounding mode).
AP_AVX512 void RowToBf16Avx512(const float* a, int k, std::uint32_t* out) {
  const __m512i abs_mask = _mm512_set1_epi32(0x7fffffff), inf = _mm512_set1_epi32(0x7f800000),
                bias = _mm512_set1_epi32(0x7fff), one = _mm512_set1_epi32(1),
                quiet = _mm512_set1_epi32(0x40);
  int l = 0;
  for (; l + 16 <= k; l += 16) {
    const __m512i u = _mm512_castps_si512(_mm512_loadu_ps(a + l));
    const __mmask16 nan = _mm512_cmpgt_epi32_mask(_mm512_and_si512(u, abs_mask), inf);
    const __m512i r =
        _mm512_srli_epi32(_mm512_add_epi32(_mm512_add_epi32(u, bias),
                                           _mm512_and_si512(_mm512_srli_epi32(u, 16), one)),
                          16);
    const __m512i y =
        _mm512_mask_blend_epi32(nan, r, _mm512_or_si512(_mm512_srli_epi32(u, 16), quiet));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(reinterpret_cast<std::uint16_t*>(out) + l),
                        _mm512_cvtepi32_epi16(y));
  }
  if (l < k) RowToBf16(a + l, k - l, out + l / 2);  // l is even
}

AP_AVX512_VNNI float AbsMaxAvx512(const float* a, int k) {
  __m512 m = _mm512_setzero_ps();
  for (int l = 0; l < k; l += 16) {
    const __m512 x = _mm512_abs_ps(_mm512_maskz_loadu_ps(TailMask(k - l), a + l));
    m = _mm512_max_ps(x, m);  // vmaxps returns its second operand for a NaN first
  }
  return HMax(m);
}

AP_AVX512_VNNI void RowToInt8Avx512(const float* a, int k, float inv, std::uint8_t* out) {
  const int padded = (k + 3) / 4 * 4;
  const __m512 vinv = _mm512_set1_ps(inv);
  const __m512i lo = _mm512_set1_epi32(-127), hi = _mm512_set1_epi32(127),
                off = _mm512_set1_epi32(128);
  for (int l = 0; l < padded; l += 16) {
    const __m512 x = _mm512_maskz_loadu_ps(TailMask(k - l), a + l);
    const __mmask16 ord = _mm512_cmp_ps_mask(x, x, _CMP_ORD_Q);
    __m512i q = _mm512_maskz_cvtps_epi32(ord, _mm512_mul_ps(x, vinv));
    q = _mm512_add_epi32(_mm512_min_epi32(_mm512_max_epi32(q, lo), hi), off);
    _mm_mask_storeu_epi8(out + l, TailMask(padded - l), _mm512_cvtepi32_epi8(q));
  }
}

// exp(x) for x <= 0 (softmax after the max is subtracted): Cephes expf polynomial after
// reduction by ln 2, scaled back with vscalefps; relative error about 2e-7.
AP_AVX512 inline __m512 Exp512(__m512 x) {
  x = _mm512_max_ps(x, _mm512_set1_ps(-87.0f));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 t = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  t = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), t);
  __m512 y = _mm512_set1_ps(1.9875691500e-4f);
  y = _mm512_fmadd_ps(y, t, _mm512_set1_ps(1.3981999507e-3f));
  y = _mm512_fmadd_ps(y, t, _mm512_set1_ps(8.3334519073e-3f));
  y = _mm512_fmadd_ps(y, t, _mm512_set1_ps(4.1665795894e-2f));
  y = _mm512_fmadd_ps(y, t, _mm512_set1_ps(1.6666665459e-1f));
  y = _mm512_fmadd_ps(y, t, _mm512_set1_ps(5.0000001201e-1f));
  y = _mm512_fmadd_ps(y, _mm512_mul_ps(t, t), _mm512_add_ps(t, _mm512_set1_ps(1.f)));
  return _mm512_scalef_ps(y, n);
}

// One query of one head over `lim` keys stored transposed, key j of dimension d at
// kt[d * ldkt + j] (ldkt a multiple of 16, readable up to the next multiple of 16 past lim):
// scores, fused softmax, O = P V. qs is the scaled query [hd]; s holds ldkt floats.
AP_AVX512 void OneQueryAvx512(const float* qs, const float* kt, int ldkt, int lim, const float* v,
                              int ldv, int hd, float* oi, float* s) {
  const int nbl = (lim + kP - 1) / kP;
  // Scores, four blocks of 16 keys at a time.
  for (int b0 = 0; b0 < nbl; b0 += 4) {
    __m512 acc0 = _mm512_setzero_ps(), acc1 = acc0, acc2 = acc0, acc3 = acc0;
    const float* base = kt + b0 * kP;
    const int cnt = std::min(4, nbl - b0);
    if (cnt == 4) {
      for (int d = 0; d < hd; ++d) {
        const __m512 qd = _mm512_set1_ps(qs[d]);
        const float* row = base + d * ldkt;
        acc0 = _mm512_fmadd_ps(qd, _mm512_load_ps(row), acc0);
        acc1 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 16), acc1);
        acc2 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 32), acc2);
        acc3 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 48), acc3);
      }
    } else {
      for (int d = 0; d < hd; ++d) {
        const __m512 qd = _mm512_set1_ps(qs[d]);
        const float* row = base + d * ldkt;
        acc0 = _mm512_fmadd_ps(qd, _mm512_load_ps(row), acc0);
        if (cnt > 1) acc1 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 16), acc1);
        if (cnt > 2) acc2 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 32), acc2);
      }
    }
    _mm512_store_ps(s + b0 * kP, acc0);
    if (cnt > 1) _mm512_store_ps(s + b0 * kP + 16, acc1);
    if (cnt > 2) _mm512_store_ps(s + b0 * kP + 32, acc2);
    if (cnt > 3) _mm512_store_ps(s + b0 * kP + 48, acc3);
  }
  // Fused softmax over the visible keys (the rest get probability 0).
  __m512 mx = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
  for (int b = 0; b < nbl; ++b)
    mx = _mm512_mask_max_ps(mx, TailMask(lim - b * kP), mx, _mm512_load_ps(s + b * kP));
  const __m512 vmax = _mm512_set1_ps(HMax(mx));
  __m512 sum = _mm512_setzero_ps();
  for (int b = 0; b < nbl; ++b) {
    const __mmask16 mask = TailMask(lim - b * kP);
    const __m512 e =
        _mm512_maskz_mov_ps(mask, Exp512(_mm512_sub_ps(_mm512_load_ps(s + b * kP), vmax)));
    sum = _mm512_add_ps(sum, e);
    _mm512_store_ps(s + b * kP, e);
  }
  const float inv = 1.f / HSum(sum);
  // O = P V, 64 columns (four vectors) at a time.
  for (int c0 = 0; c0 < hd; c0 += 64) {
    const int cols = std::min(64, hd - c0);
    const __mmask16 m0 = TailMask(cols), m1 = TailMask(cols - 16), m2 = TailMask(cols - 32),
                    m3 = TailMask(cols - 48);
    __m512 o0 = _mm512_setzero_ps(), o1 = o0, o2 = o0, o3 = o0;
    const float* vb = v + c0;
    for (int j = 0; j < lim; ++j) {
      const __m512 p = _mm512_set1_ps(s[j]);
      const float* vj = vb + j * ldv;
      o0 = _mm512_fmadd_ps(p, _mm512_maskz_loadu_ps(m0, vj), o0);
      if (cols > 16) o1 = _mm512_fmadd_ps(p, _mm512_maskz_loadu_ps(m1, vj + 16), o1);
      if (cols > 32) o2 = _mm512_fmadd_ps(p, _mm512_maskz_loadu_ps(m2, vj + 32), o2);
      if (cols > 48) o3 = _mm512_fmadd_ps(p, _mm512_maskz_loadu_ps(m3, vj + 48), o3);
    }
    const __m512 vinv = _mm512_set1_ps(inv);
    _mm512_mask_storeu_ps(oi + c0, m0, _mm512_mul_ps(o0, vinv));
    if (cols > 16) _mm512_mask_storeu_ps(oi + c0 + 16, m1, _mm512_mul_ps(o1, vinv));
    if (cols > 32) _mm512_mask_storeu_ps(oi + c0 + 32, m2, _mm512_mul_ps(o2, vinv));
    if (cols > 48) _mm512_mask_storeu_ps(oi + c0 + 48, m3, _mm512_mul_ps(o3, vinv));
  }
}

AP_AVX512 void AttentionAvx512(const float* q, int ldq, int tq, const float* k, int ldk,
                               const float* v, int ldv, int tk, int heads, int hd,
                               int causal_offset, float* o, int ldo, float* scratch) {
  const int tkp = RoundUp(tk, kP);
  float* kt = scratch;       // [hd][tkp]: this head's keys, transposed
  float* s = kt + hd * tkp;  // [tkp]: scores, then probabilities
  float* qs = s + tkp;       // [hd]: the scaled query
  const float scale = 1.f / std::sqrt(static_cast<float>(hd));
  for (int d = 0; d < hd; ++d)
    for (int j = tk; j < tkp; ++j) kt[d * tkp + j] = 0.f;
  for (int h = 0; h < heads; ++h) {
    for (int j = 0; j < tk; ++j) {
      const float* kj = k + j * ldk + h * hd;
      for (int d = 0; d < hd; ++d) kt[d * tkp + j] = kj[d];
    }
    for (int i = 0; i < tq; ++i) {
      const int lim = causal_offset < 0 ? tk : std::min(tk, i + causal_offset + 1);
      const float* qi = q + i * ldq + h * hd;
      for (int d = 0; d < hd; ++d) qs[d] = qi[d] * scale;
      OneQueryAvx512(qs, kt, tkp, lim, v + h * hd, ldv, hd, o + i * ldo + h * hd, s);
    }
  }
}

AP_AVX512 void CachedAttentionAvx512(const float* q, const float* kt, int ldkt, const float* v,
                                     int ldv, int tk, int heads, int hd, float* o, float* scratch) {
  float* s = scratch;    // [ldkt]
  float* qs = s + ldkt;  // [hd]
  const float scale = 1.f / std::sqrt(static_cast<float>(hd));
  for (int h = 0; h < heads; ++h) {
    for (int d = 0; d < hd; ++d) qs[d] = q[h * hd + d] * scale;
    OneQueryAvx512(qs, kt + h * hd * ldkt, ldkt, tk, v + h * hd, ldv, hd, o + h * hd, s);
  }
}

AP_AVX512 void LayerNormAvx512(float* x, int ld, int m, int d, const float* g, const float* b,
                               float eps) {
  for (int i = 0; i < m; ++i) {
    float* xi = x + i * ld;
    __m512 acc = _mm512_setzero_ps();
    for (int j = 0; j < d; j += 16)
      acc = _mm512_add_ps(acc, _mm512_maskz_loadu_ps(TailMask(d - j), xi + j));
    const float mean = HSum(acc) / static_cast<float>(d);
    const __m512 vm = _mm512_set1_ps(mean);
    __m512 var = _mm512_setzero_ps();
    for (int j = 0; j < d; j += 16) {
      const __mmask16 mask = TailMask(d - j);
      const __m512 t = _mm512_maskz_sub_ps(mask, _mm512_maskz_loadu_ps(mask, xi + j), vm);
      var = _mm512_fmadd_ps(t, t, var);
    }
    const float inv = 1.f / std::sqrt(HSum(var) / static_cast<float>(d) + eps);
    const __m512 vinv = _mm512_set1_ps(inv);
    for (int j = 0; j < d; j += 16) {
      const __mmask16 mask = TailMask(d - j);
      const __m512 t = _mm512_mul_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(mask, xi + j), vm), vinv);
      const __m512 y = _mm512_fmadd_ps(t, _mm512_maskz_loadu_ps(mask, g + j),
                                       _mm512_maskz_loadu_ps(mask, b + j));
      _mm512_mask_storeu_ps(xi + j, mask, y);
    }
  }
}

#endif  // AP_HAVE_AVX512_KERNELS

// ---------------------------------------------------------------------------------------------
// WebAssembly SIMD128 implementation (the module's build has -msimd128): the AVX-512 path's
// panels with 128-bit vectors and without FMA. Float32 sums are each product rounded, then
// added, in order of k. bf16 and int8 give the portable loops' bits: the same products summed
// in the same order (bf16) or exactly (int8), and the same epilogue (Finish; int8's std::fma).

#if AP_HAVE_SIMD128_KERNELS

// The epilogue of MR rows of 16 NP float32 sums (acc[i][4 p + v]: columns 16 p + 4 v ..+ 4):
// y = acc + bias (+ R), then ReLU as std::max (pmax), the first `ncols` columns stored.
template <int MR, int NP>
__attribute__((always_inline)) inline void StoreSimd(v128_t (&acc)[MR][4 * NP], const float* bias,
                                                     float* c, int ldc, const float* r, int ldr,
                                                     bool relu, int ncols) {
  const v128_t zero = wasm_f32x4_splat(0.f);
  for (int v = 0; v < 4 * NP; ++v) {
    const int valid = ncols - 4 * v;
    if (valid <= 0) break;
    const v128_t bb = wasm_v128_load(bias + 4 * v);
    for (int i = 0; i < MR; ++i) {
      v128_t y = wasm_f32x4_add(acc[i][v], bb);
      float* ci = c + i * ldc + 4 * v;
      const float* ri = r ? r + i * ldr + 4 * v : nullptr;
      if (valid >= 4) {
        if (ri) y = wasm_f32x4_add(y, wasm_v128_load(ri));
        if (relu) y = wasm_f32x4_pmax(y, zero);
        wasm_v128_store(ci, y);
      } else {
        float t[4];
        wasm_v128_store(t, y);
        for (int e = 0; e < valid; ++e) ci[e] = Finish(t[e], ri ? ri + e : nullptr, relu);
      }
    }
  }
}

// C[0..MR, 0..16 NP) for NP consecutive panels, float32.
template <int MR, int NP>
void MicroF32Simd(const Block& q) {
  const std::size_t ps = static_cast<std::size_t>(q.kg) * kP;
  const float* b = q.w->w() + q.panel * ps;
  v128_t acc[MR][4 * NP];
  for (int i = 0; i < MR; ++i)
    for (int v = 0; v < 4 * NP; ++v) acc[i][v] = wasm_f32x4_splat(0.f);
  for (int l = 0; l < q.kg; ++l) {
    v128_t bv[4 * NP];
    for (int p = 0; p < NP; ++p)
      for (int v = 0; v < 4; ++v) bv[4 * p + v] = wasm_v128_load(b + p * ps + l * kP + 4 * v);
    for (int i = 0; i < MR; ++i) {
      const v128_t av = wasm_f32x4_splat(q.a[i * q.lda + l]);
      for (int v = 0; v < 4 * NP; ++v)
        acc[i][v] = wasm_f32x4_add(acc[i][v], wasm_f32x4_mul(av, bv[v]));
    }
  }
  StoreSimd<MR, NP>(acc, q.w->bias() + q.panel * kP, q.c, q.ldc, q.r, q.ldr, q.relu, q.ncols);
}

// The same with bfloat16 pairs (a 32-bit word: the even k in the low half): a bfloat16 is the
// high half of its float32, so each half becomes a float exactly; the odd product is added
// first, as LinearBf16Portable (and vdpbf16ps) do.
template <int MR, int NP>
void MicroBf16Simd(const Block& q) {
  const std::size_t ps = static_cast<std::size_t>(q.kg) * kP * 2;
  const std::uint16_t* b = q.w->w_bf16() + q.panel * ps;
  const v128_t high = wasm_i32x4_splat(static_cast<int>(0xffff0000u));
  v128_t acc[MR][4 * NP];
  for (int i = 0; i < MR; ++i)
    for (int v = 0; v < 4 * NP; ++v) acc[i][v] = wasm_f32x4_splat(0.f);
  for (int l = 0; l < q.kg; ++l) {
    v128_t lo[4 * NP], hi[4 * NP];
    for (int p = 0; p < NP; ++p)
      for (int v = 0; v < 4; ++v) {
        const v128_t raw = wasm_v128_load(b + p * ps + l * kP * 2 + 8 * v);
        lo[4 * p + v] = wasm_i32x4_shl(raw, 16);
        hi[4 * p + v] = wasm_v128_and(raw, high);
      }
    for (int i = 0; i < MR; ++i) {
      const v128_t word = wasm_i32x4_splat(static_cast<int>(q.aq[i * q.lda + l]));
      const v128_t alo = wasm_i32x4_shl(word, 16), ahi = wasm_v128_and(word, high);
      for (int v = 0; v < 4 * NP; ++v) {
        acc[i][v] = wasm_f32x4_add(acc[i][v], wasm_f32x4_mul(ahi, hi[v]));
        acc[i][v] = wasm_f32x4_add(acc[i][v], wasm_f32x4_mul(alo, lo[v]));
      }
    }
  }
  StoreSimd<MR, NP>(acc, q.w->bias() + q.panel * kP, q.c, q.ldc, q.r, q.ldr, q.relu, q.ncols);
}

// The same with int8 quadruples: 16 bytes of a panel's group are 4 columns x 4 k; widened to
// 16 bits, each half (2 columns) meets the row's 4 unsigned bytes (repeated) in i32x4.dot_i16x8_s,
// which leaves two partial sums per column, added after the loop. Then LinearInt8Portable's
// epilogue: the offset of 128 removed, std::fma with the scales and the bias, Finish.
template <int MR, int NP>
void MicroInt8Simd(const Block& q) {
  const std::size_t ps = static_cast<std::size_t>(q.kg) * kP * 4;
  const std::int8_t* b = q.w->w_int8() + q.panel * ps;
  v128_t acc[MR][8 * NP];
  for (int i = 0; i < MR; ++i)
    for (int v = 0; v < 8 * NP; ++v) acc[i][v] = wasm_i32x4_splat(0);
  for (int l = 0; l < q.kg; ++l) {
    v128_t wv[8 * NP];
    for (int p = 0; p < NP; ++p)
      for (int v = 0; v < 4; ++v) {
        const v128_t raw = wasm_v128_load(b + p * ps + l * kP * 4 + 16 * v);
        wv[8 * p + 2 * v] = wasm_i16x8_extend_low_i8x16(raw);
        wv[8 * p + 2 * v + 1] = wasm_i16x8_extend_high_i8x16(raw);
      }
    for (int i = 0; i < MR; ++i) {
      const v128_t av =
          wasm_u16x8_extend_low_u8x16(wasm_i32x4_splat(static_cast<int>(q.aq[i * q.lda + l])));
      for (int v = 0; v < 8 * NP; ++v)
        acc[i][v] = wasm_i32x4_add(acc[i][v], wasm_i32x4_dot_i16x8(wv[v], av));
    }
  }
  for (int p = 0; p < NP; ++p) {
    const int col = (q.panel + p) * kP;
    for (int v = 0; v < 4; ++v) {
      const int valid = std::min(4, q.ncols - 16 * p - 4 * v);
      if (valid <= 0) break;
      const int j0 = col + 4 * v;
      for (int i = 0; i < MR; ++i) {
        const v128_t x = acc[i][8 * p + 2 * v], y = acc[i][8 * p + 2 * v + 1];
        const v128_t sum = wasm_i32x4_add(wasm_i32x4_shuffle(x, y, 0, 2, 4, 6),
                                          wasm_i32x4_shuffle(x, y, 1, 3, 5, 7));
        std::int32_t s[4];
        wasm_v128_store(s, sum);
        float* ci = q.c + i * q.ldc + 16 * p + 4 * v;
        const float* ri = q.r ? q.r + i * q.ldr + 16 * p + 4 * v : nullptr;
        for (int e = 0; e < valid; ++e) {
          const int j = j0 + e;
          const float yj = std::fma(static_cast<float>(s[e] - q.w->offsets()[j]),
                                    q.ascale[i] * q.w->scales()[j], q.w->bias()[j]);
          ci[e] = Finish(yj, ri ? ri + e : nullptr, q.relu);
        }
      }
    }
  }
}

template <int MR, int NP>
struct RunF32Simd {
  static void Run(const Block& q) { MicroF32Simd<MR, NP>(q); }
};
template <int MR, int NP>
struct RunBf16Simd {
  static void Run(const Block& q) { MicroBf16Simd<MR, NP>(q); }
};
template <int MR, int NP>
struct RunInt8Simd {
  static void Run(const Block& q) { MicroInt8Simd<MR, NP>(q); }
};

// Runs Micro<mr, NP> for mr in 1..3.
template <template <int, int> class Micro, int NP>
void RowsOfSimd(int mr, const Block& q) {
  switch (mr) {
    case 1:
      return Micro<1, NP>::Run(q);
    case 2:
      return Micro<2, NP>::Run(q);
    case 3:
      return Micro<3, NP>::Run(q);
    default:
      break;
  }
}

// The blocking: one row against kOneRowPanels panels at a time, or up to kRows rows against one
// panel (about 8 to 12 accumulators: V8 keeps 16 vector registers on x86-64); every output
// element is summed over k in order by one lane, whatever the blocking.
template <template <int, int> class Micro, int kOneRowPanels, int kRows>
void LinearSimd128(Block q, int m) {
  const int n = q.w->n(), panels = (n + kP - 1) / kP;
  const int group = m == 1 ? kOneRowPanels : 1, mr_max = m == 1 ? 1 : kRows;
  const float* a0 = q.a;
  const std::uint32_t* aq0 = q.aq;
  const float* as0 = q.ascale;
  float* c0 = q.c;
  const float* r0 = q.r;
  for (int p = 0; p < panels;) {
    const int np = std::min(group, panels - p);
    q.panel = p;
    q.ncols = std::min(n - p * kP, np * kP);
    for (int i0 = 0; i0 < m; i0 += mr_max) {
      const int mr = std::min(mr_max, m - i0);
      if (a0) q.a = a0 + i0 * q.lda;
      if (aq0) q.aq = aq0 + i0 * q.lda;
      if (as0) q.ascale = as0 + i0;
      q.c = c0 + i0 * q.ldc + p * kP;
      q.r = r0 ? r0 + i0 * q.ldr + p * kP : nullptr;
      if (np == 2)
        RowsOfSimd<Micro, 2>(mr, q);
      else
        RowsOfSimd<Micro, 1>(mr, q);
    }
    p += np;
  }
}

#endif  // AP_HAVE_SIMD128_KERNELS

}  // namespace

Isa BestIsa() {
  static const Isa best = AP_HAVE_SIMD128_KERNELS ? Isa::kSimd128
                          : CpuHasAvx512()        ? Isa::kAvx512
                                                  : Isa::kPortable;
  return best;
}

Isa DefaultIsa() { return DefaultIsaRef(); }

void SetDefaultIsa(Isa isa) {
  if (isa == Isa::kAvx512 && BestIsa() != Isa::kAvx512)
    throw Error("runtime kernels: this CPU has no AVX-512 (F, VL, DQ); use the portable kernels");
  if (isa == Isa::kSimd128 && BestIsa() != Isa::kSimd128)
    throw Error("runtime kernels: the SIMD128 kernels are WebAssembly's; use the portable kernels");
  DefaultIsaRef() = isa;
}

const char* IsaName(Isa isa) {
  return isa == Isa::kAvx512 ? "avx512" : isa == Isa::kSimd128 ? "simd128" : "portable";
}

const char* PrecisionName(Precision p) {
  return p == Precision::kBF16 ? "bf16" : p == Precision::kInt8 ? "int8" : "f32";
}

bool ParsePrecision(const std::string& name, Precision* out) {
  for (Precision p : {Precision::kF32, Precision::kBF16, Precision::kInt8})
    if (name == PrecisionName(p)) {
      *out = p;
      return true;
    }
  return false;
}

bool HasFastPrecision(Precision p) {
  static const bool bf16 = CpuHas(Precision::kBF16), int8 = CpuHas(Precision::kInt8);
  return p == Precision::kF32 || (p == Precision::kBF16 ? bf16 : int8);
}

void* AlignedZeroAlloc(std::size_t bytes) {
  const std::size_t rounded = (bytes + 63) / 64 * 64;
  void* mem = std::aligned_alloc(64, rounded);
  if (!mem)
    throw Error("runtime kernels: out of memory allocating " + std::to_string(rounded) + " bytes");
  std::memset(mem, 0, rounded);
  return mem;
}

void AlignedFree(void* p) { std::free(p); }

void PackedLinear::Pack(const float* w, const float* bias, int n, int k, Isa isa,
                        Precision precision) {
  if (precision == Precision::kInt8 && k > kMaxInt8K) precision = Precision::kF32;
  if (isa != Isa::kPortable && isa != BestIsa()) isa = Isa::kPortable;
  if (isa != Isa::kPortable && !HasFastPrecision(precision)) isa = Isa::kPortable;
  isa_ = isa;
  precision_ = precision;
  n_ = n;
  k_ = k;
  const std::size_t nn = static_cast<std::size_t>(n), kk = static_cast<std::size_t>(k);
  const int panels = (n + kP - 1) / kP;
  const std::size_t cols = static_cast<std::size_t>(panels) * kP;
  for (AlignedFloats* f : {&w_, &bias_, &scale_}) f->Resize(0);
  wb_.Resize(0);
  wq_.Resize(0);
  comp_.Resize(0);
  if (precision == Precision::kF32 && isa == Isa::kPortable) {
    w_.Resize(nn * kk);
    std::copy(w, w + nn * kk, w_.data());
    bias_.Resize(nn);
    std::copy(bias, bias + nn, bias_.data());
    return;
  }
  bias_.Resize(cols);
  std::copy(bias, bias + nn, bias_.data());
  if (precision == Precision::kF32) {
    w_.Resize(cols * kk);
    float* out = w_.data();
    for (int p = 0; p < panels; ++p)
      for (int l = 0; l < k; ++l)
        for (int c = 0; c < kP; ++c) {
          const int j = p * kP + c;
          out[(static_cast<std::size_t>(p) * kk + l) * kP + c] = j < n ? w[j * kk + l] : 0.f;
        }
    return;
  }
  // [panel][group][16][G]: the G consecutive k of a column side by side.
  const int G = GroupOf(precision);
  const std::size_t groups = static_cast<std::size_t>((k + G - 1) / G);
  auto at = [&](int j, std::size_t l) {
    const std::size_t p = static_cast<std::size_t>(j / kP), c = static_cast<std::size_t>(j % kP);
    return ((p * groups + l / G) * kP + c) * G + l % G;
  };
  if (precision == Precision::kBF16) {
    wb_.Resize(cols * groups * G);
    for (int j = 0; j < n; ++j)
      for (std::size_t l = 0; l < kk; ++l) wb_.data()[at(j, l)] = ToBf16(w[j * kk + l]);
    return;
  }
  wq_.Resize(cols * groups * G);
  scale_.Resize(cols);
  comp_.Resize(cols);
  for (int j = 0; j < n; ++j) {
    const float* wj = w + j * kk;
    float amax = 0.f;
    for (std::size_t l = 0; l < kk; ++l) amax = std::max(amax, std::abs(wj[l]));
    const float inv = amax > 0.f ? 127.f / amax : 0.f;
    scale_.data()[j] = amax / 127.f;
    std::int32_t sum = 0;
    for (std::size_t l = 0; l < kk; ++l) {
      const int q = static_cast<int>(std::clamp(std::nearbyint(wj[l] * inv), -127.f, 127.f));
      wq_.data()[at(j, l)] = static_cast<std::int8_t>(q);
      sum += q;
    }
    comp_.data()[j] = 128 * sum;
  }
}

namespace {

// Rows of A converted for a product at kBF16 / kInt8 into the per-thread buffer (row stride
// `groups` words; int8 rows' scales max |x| / 127 in ThreadRows().scales), vectorised where the
// product runs on AVX-512 (the same bits either way).
const std::uint32_t* ConvertRows(const float* a, int lda, int m, const PackedLinear& w) {
  const int k = w.k(), g = (k + GroupOf(w.precision()) - 1) / GroupOf(w.precision());
  [[maybe_unused]] const bool avx = AP_HAVE_AVX512_KERNELS && w.isa() == Isa::kAvx512;
  ConvertedRows& t = ThreadRows();
  const std::size_t need = static_cast<std::size_t>(m) * static_cast<std::size_t>(g);
  if (t.words.size() < need) t.words.resize(need);
  if (t.scales.size() < static_cast<std::size_t>(m)) t.scales.resize(static_cast<std::size_t>(m));
  for (int i = 0; i < m; ++i) {
    const float* ai = a + static_cast<std::size_t>(i) * lda;
    std::uint32_t* wi = t.words.data() + static_cast<std::size_t>(i) * g;
    if (w.precision() == Precision::kBF16) {
#if AP_HAVE_AVX512_KERNELS
      if (avx) {
        RowToBf16Avx512(ai, k, wi);
        continue;
      }
#endif
      RowToBf16(ai, k, wi);
      continue;
    }
    auto* bytes = reinterpret_cast<std::uint8_t*>(wi);
    float amax = 0.f;
#if AP_HAVE_AVX512_KERNELS
    amax = avx ? AbsMaxAvx512(ai, k) : AbsMax(ai, k);
#else
    amax = AbsMax(ai, k);
#endif
    const float inv = amax > 0.f ? 127.f / amax : 0.f;
    t.scales[static_cast<std::size_t>(i)] = amax / 127.f;
#if AP_HAVE_AVX512_KERNELS
    if (avx) {
      RowToInt8Avx512(ai, k, inv, bytes);
      continue;
    }
#endif
    RowToInt8(ai, k, inv, bytes);
  }
  return t.words.data();
}

#if AP_HAVE_AVX512_KERNELS || AP_HAVE_SIMD128_KERNELS
// Linear's operands as the kernels read them (each kernel sets the panel and columns it runs):
// float32 rows, or the rows converted to bf16 pairs / int8 quadruples with their scales.
Block LinearOperands(const float* a, int lda, const std::uint32_t* aq, const float* ascale,
                     const PackedLinear& w, float* c, int ldc, const float* r, int ldr, bool relu) {
  Block q{};
  q.w = &w;
  q.c = c;
  q.ldc = ldc;
  q.r = r;
  q.ldr = ldr;
  q.relu = relu;
  switch (w.precision()) {
    case Precision::kF32:
      q.a = a;
      q.lda = lda;
      q.kg = w.k();
      break;
    case Precision::kBF16:
      q.aq = aq;
      q.lda = q.kg = (w.k() + 1) / 2;
      break;
    case Precision::kInt8:
      q.aq = aq;
      q.ascale = ascale;
      q.lda = q.kg = (w.k() + 3) / 4;
      break;
  }
  return q;
}
#endif

}  // namespace

void Linear(const float* a, int lda, int m, const PackedLinear& w, float* c, int ldc,
            const float* r, int ldr, bool relu) {
  if (m <= 0) return;
  const std::uint32_t* aq = w.precision() == Precision::kF32 ? nullptr : ConvertRows(a, lda, m, w);
  const float* ascale = ThreadRows().scales.data();
#if AP_HAVE_AVX512_KERNELS
  if (w.isa() == Isa::kAvx512) {
    const Block q = LinearOperands(a, lda, aq, ascale, w, c, ldc, r, ldr, relu);
    switch (w.precision()) {
      case Precision::kF32:
        return LinearAvx512<RunF32, 0>(q, m);
      case Precision::kBF16:
        return LinearAvx512<RunBf16, 0>(q, m);
      case Precision::kInt8:
        return LinearAvx512<RunInt8, 16>(q, m);
    }
  }
#endif
#if AP_HAVE_SIMD128_KERNELS
  if (w.isa() == Isa::kSimd128) {
    const Block q = LinearOperands(a, lda, aq, ascale, w, c, ldc, r, ldr, relu);
    switch (w.precision()) {
      case Precision::kF32:
        return LinearSimd128<RunF32Simd, 2, 3>(q, m);
      case Precision::kBF16:
        return LinearSimd128<RunBf16Simd, 2, 3>(q, m);
      case Precision::kInt8:
        return LinearSimd128<RunInt8Simd, 1, 2>(q, m);
    }
  }
#endif
  switch (w.precision()) {
    case Precision::kF32:
      return LinearPortable(a, lda, m, w, c, ldc, r, ldr, relu);
    case Precision::kBF16:
      return LinearBf16Portable(aq, m, w, c, ldc, r, ldr, relu);
    case Precision::kInt8:
      return LinearInt8Portable(aq, ascale, m, w, c, ldc, r, ldr, relu);
  }
}

std::size_t AttentionScratchFloats(int tk, int head_dim) {
  const std::size_t tkp = static_cast<std::size_t>(RoundUp(std::max(tk, 1), kP));
  return tkp * static_cast<std::size_t>(head_dim) + tkp + static_cast<std::size_t>(head_dim) + 16;
}

void Attention(Isa isa, const float* q, int ldq, int tq, const float* k, int ldk, const float* v,
               int ldv, int tk, int heads, int head_dim, int causal_offset, float* o, int ldo,
               float* scratch) {
#if AP_HAVE_AVX512_KERNELS
  if (isa == Isa::kAvx512 && BestIsa() == Isa::kAvx512)
    return AttentionAvx512(q, ldq, tq, k, ldk, v, ldv, tk, heads, head_dim, causal_offset, o, ldo,
                           scratch);
#endif
  (void)isa;
  AttentionPortable(q, ldq, tq, k, ldk, v, ldv, tk, heads, head_dim, causal_offset, o, ldo,
                    scratch);
}

std::size_t CachedAttentionScratchFloats(int ldkt, int head_dim) {
  return static_cast<std::size_t>(ldkt) + static_cast<std::size_t>(head_dim) + 16;
}

void CachedAttention(Isa isa, const float* q, const float* kt, int ldkt, const float* v, int ldv,
                     int tk, int heads, int head_dim, float* o, float* scratch) {
#if AP_HAVE_AVX512_KERNELS
  if (isa == Isa::kAvx512 && BestIsa() == Isa::kAvx512)
    return CachedAttentionAvx512(q, kt, ldkt, v, ldv, tk, heads, head_dim, o, scratch);
#endif
  (void)isa;
  CachedAttentionPortable(q, kt, ldkt, v, ldv, tk, heads, head_dim, o, scratch);
}

void LayerNorm(Isa isa, float* x, int ld, int m, int d, const float* gamma, const float* beta,
               float eps) {
#if AP_HAVE_AVX512_KERNELS
  if (isa == Isa::kAvx512 && BestIsa() == Isa::kAvx512)
    return LayerNormAvx512(x, ld, m, d, gamma, beta, eps);
#endif
  (void)isa;
  LayerNormPortable(x, ld, m, d, gamma, beta, eps);
}

}  // namespace kernels
}  // namespace ap
