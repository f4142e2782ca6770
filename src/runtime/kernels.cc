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

#include "core/error.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define AP_HAVE_AVX512_KERNELS 1
#include <immintrin.h>
#define AP_AVX512 __attribute__((target("avx512f,avx512vl,avx512dq,avx2,fma")))
#else
#define AP_HAVE_AVX512_KERNELS 0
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
// AVX-512 implementation.

#if AP_HAVE_AVX512_KERNELS

AP_AVX512 inline __mmask16 TailMask(int valid) {
  return valid >= 16 ? static_cast<__mmask16>(0xFFFF)
                     : static_cast<__mmask16>((1u << std::max(valid, 0)) - 1u);
}

// C[0..MR, 0..16 NP) for NP consecutive panels starting at `b` (panel stride ps floats).
template <int MR, int NP>
AP_AVX512 void MicroAvx512(const float* a, int lda, const float* b, std::size_t ps, int k,
                           const float* bias, float* c, int ldc, const float* r, int ldr, bool relu,
                           int ncols) {
  __m512 acc[MR][NP];
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_setzero_ps();
  for (int l = 0; l < k; ++l) {
    __m512 bv[NP];
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) bv[p] = _mm512_load_ps(b + p * ps + l * kP);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const __m512 av = _mm512_set1_ps(a[i * lda + l]);
#pragma GCC unroll 4
      for (int p = 0; p < NP; ++p) acc[i][p] = _mm512_fmadd_ps(av, bv[p], acc[i][p]);
    }
  }
  const __m512 zero = _mm512_setzero_ps();
#pragma GCC unroll 4
  for (int p = 0; p < NP; ++p) {
    const int valid = ncols - p * kP;
    if (valid <= 0) break;
    const __mmask16 mask = TailMask(valid);
    const __m512 bb = _mm512_load_ps(bias + p * kP);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      __m512 y = _mm512_add_ps(acc[i][p], bb);
      if (r) y = _mm512_add_ps(y, _mm512_maskz_loadu_ps(mask, r + i * ldr + p * kP));
      if (relu) y = _mm512_max_ps(y, zero);
      _mm512_mask_storeu_ps(c + i * ldc + p * kP, mask, y);
    }
  }
}

template <int NP>
AP_AVX512 void RowsAvx512(int mr, const float* a, int lda, const float* b, std::size_t ps, int k,
                          const float* bias, float* c, int ldc, const float* r, int ldr, bool relu,
                          int ncols) {
#define AP_MICRO(MR)                                                            \
  case MR:                                                                      \
    if constexpr (MR * NP <= 16)                                                \
      MicroAvx512<MR, NP>(a, lda, b, ps, k, bias, c, ldc, r, ldr, relu, ncols); \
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

AP_AVX512 void LinearAvx512(const float* a, int lda, int m, const PackedLinear& w, float* c,
                            int ldc, const float* r, int ldr, bool relu) {
  const int n = w.n(), k = w.k();
  const int panels = (n + kP - 1) / kP;
  const std::size_t ps = static_cast<std::size_t>(k) * kP;
  // Few rows (per-frame steps): four panels at once for more independent accumulators.
  const int group = m <= 2 ? 4 : 2;
  const int mr_max = m <= 2 ? 2 : 8;
  for (int p = 0; p < panels;) {
    const int np = std::min(group, panels - p);
    const int np_run = np >= 4 ? 4 : np >= 2 ? 2 : 1;
    const int ncols = std::min(n - p * kP, np_run * kP);
    const float* b = w.w() + p * ps;
    const float* bias = w.bias() + p * kP;
    for (int i0 = 0; i0 < m; i0 += mr_max) {
      const int mr = std::min(mr_max, m - i0);
      const float* ai = a + i0 * lda;
      float* ci = c + i0 * ldc + p * kP;
      const float* ri = r ? r + i0 * ldr + p * kP : nullptr;
      if (np_run == 4)
        RowsAvx512<4>(mr, ai, lda, b, ps, k, bias, ci, ldc, ri, ldr, relu, ncols);
      else if (np_run == 2)
        RowsAvx512<2>(mr, ai, lda, b, ps, k, bias, ci, ldc, ri, ldr, relu, ncols);
      else
        RowsAvx512<1>(mr, ai, lda, b, ps, k, bias, ci, ldc, ri, ldr, relu, ncols);
    }
    p += np_run;
  }
}

AP_AVX512 inline float HSum(__m512 v) { return _mm512_reduce_add_ps(v); }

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

AP_AVX512 void AttentionAvx512(const float* q, int ldq, int tq, const float* k, int ldk,
                               const float* v, int ldv, int tk, int heads, int hd,
                               int causal_offset, float* o, int ldo, float* scratch) {
  const int tkp = RoundUp(tk, kP);
  const int nb = tkp / kP;
  float* kt = scratch;       // [hd][tkp]: this head's keys, transposed
  float* s = kt + hd * tkp;  // [tkp]: scores, then probabilities
  float* qs = s + tkp;       // [hd]: the scaled query
  const float scale = 1.f / std::sqrt(static_cast<float>(hd));
  const __m512 neg_inf = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
  for (int d = 0; d < hd; ++d)
    for (int j = tk; j < tkp; ++j) kt[d * tkp + j] = 0.f;
  for (int h = 0; h < heads; ++h) {
    for (int j = 0; j < tk; ++j) {
      const float* kj = k + j * ldk + h * hd;
      for (int d = 0; d < hd; ++d) kt[d * tkp + j] = kj[d];
    }
    for (int i = 0; i < tq; ++i) {
      const int lim = causal_offset < 0 ? tk : std::min(tk, i + causal_offset + 1);
      const int nbl = (lim + kP - 1) / kP;
      const float* qi = q + i * ldq + h * hd;
      for (int d = 0; d < hd; ++d) qs[d] = qi[d] * scale;
      // Scores, four blocks of 16 keys at a time.
      for (int b0 = 0; b0 < nbl; b0 += 4) {
        __m512 acc0 = _mm512_setzero_ps(), acc1 = acc0, acc2 = acc0, acc3 = acc0;
        const float* base = kt + b0 * kP;
        const int cnt = std::min(4, nbl - b0);
        if (cnt == 4) {
          for (int d = 0; d < hd; ++d) {
            const __m512 qd = _mm512_set1_ps(qs[d]);
            const float* row = base + d * tkp;
            acc0 = _mm512_fmadd_ps(qd, _mm512_load_ps(row), acc0);
            acc1 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 16), acc1);
            acc2 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 32), acc2);
            acc3 = _mm512_fmadd_ps(qd, _mm512_load_ps(row + 48), acc3);
          }
        } else {
          for (int d = 0; d < hd; ++d) {
            const __m512 qd = _mm512_set1_ps(qs[d]);
            const float* row = base + d * tkp;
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
      __m512 mx = neg_inf;
      for (int b = 0; b < nbl; ++b)
        mx = _mm512_mask_max_ps(mx, TailMask(lim - b * kP), mx, _mm512_load_ps(s + b * kP));
      const __m512 vmax = _mm512_set1_ps(_mm512_reduce_max_ps(mx));
      __m512 sum = _mm512_setzero_ps();
      for (int b = 0; b < nbl; ++b) {
        const __mmask16 mask = TailMask(lim - b * kP);
        const __m512 e =
            _mm512_maskz_mov_ps(mask, Exp512(_mm512_sub_ps(_mm512_load_ps(s + b * kP), vmax)));
        sum = _mm512_add_ps(sum, e);
        _mm512_store_ps(s + b * kP, e);
      }
      const float inv = 1.f / HSum(sum);
      (void)nb;
      // O = P V, 64 columns (four vectors) at a time.
      float* oi = o + i * ldo + h * hd;
      for (int c0 = 0; c0 < hd; c0 += 64) {
        const int cols = std::min(64, hd - c0);
        const __mmask16 m0 = TailMask(cols), m1 = TailMask(cols - 16), m2 = TailMask(cols - 32),
                        m3 = TailMask(cols - 48);
        __m512 o0 = _mm512_setzero_ps(), o1 = o0, o2 = o0, o3 = o0;
        const float* vb = v + h * hd + c0;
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

}  // namespace

Isa BestIsa() {
  static const Isa best = CpuHasAvx512() ? Isa::kAvx512 : Isa::kPortable;
  return best;
}

Isa DefaultIsa() { return DefaultIsaRef(); }

void SetDefaultIsa(Isa isa) {
  if (isa == Isa::kAvx512 && BestIsa() != Isa::kAvx512)
    throw Error("runtime kernels: this CPU has no AVX-512 (F, VL, DQ); use the portable kernels");
  DefaultIsaRef() = isa;
}

const char* IsaName(Isa isa) { return isa == Isa::kAvx512 ? "avx512" : "portable"; }

void AlignedFloats::Free::operator()(float* p) const { std::free(p); }

void AlignedFloats::Resize(std::size_t n) {
  p_.reset();
  n_ = 0;
  if (n == 0) return;
  const std::size_t bytes = (n * sizeof(float) + 63) / 64 * 64;
  void* mem = std::aligned_alloc(64, bytes);
  if (!mem)
    throw Error("runtime kernels: out of memory allocating " + std::to_string(bytes) + " bytes");
  std::memset(mem, 0, bytes);
  p_.reset(static_cast<float*>(mem));
  n_ = n;
}

void PackedLinear::Pack(const float* w, const float* bias, int n, int k, Isa isa) {
  if (isa == Isa::kAvx512 && BestIsa() != Isa::kAvx512) isa = Isa::kPortable;
  isa_ = isa;
  n_ = n;
  k_ = k;
  const std::size_t nn = static_cast<std::size_t>(n), kk = static_cast<std::size_t>(k);
  if (isa == Isa::kPortable) {
    w_.Resize(nn * kk);
    std::copy(w, w + nn * kk, w_.data());
    bias_.Resize(nn);
    std::copy(bias, bias + nn, bias_.data());
    return;
  }
  const int panels = (n + kP - 1) / kP;
  w_.Resize(static_cast<std::size_t>(panels) * kk * kP);
  bias_.Resize(static_cast<std::size_t>(panels) * kP);
  float* out = w_.data();
  for (int p = 0; p < panels; ++p)
    for (int l = 0; l < k; ++l)
      for (int c = 0; c < kP; ++c) {
        const int j = p * kP + c;
        out[(static_cast<std::size_t>(p) * kk + l) * kP + c] = j < n ? w[j * kk + l] : 0.f;
      }
  std::copy(bias, bias + nn, bias_.data());
}

void Linear(const float* a, int lda, int m, const PackedLinear& w, float* c, int ldc,
            const float* r, int ldr, bool relu) {
  if (m <= 0) return;
#if AP_HAVE_AVX512_KERNELS
  if (w.isa() == Isa::kAvx512) return LinearAvx512(a, lda, m, w, c, ldc, r, ldr, relu);
#endif
  LinearPortable(a, lda, m, w, c, ldc, r, ldr, relu);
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
