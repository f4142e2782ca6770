// Single-core kernels of the runtime network (network.h): matrix products against pre-packed
// weights with a fused bias / residual / ReLU epilogue, multi-head attention with a fused
// softmax, and LayerNorm. Three implementations, chosen when the weights are packed:
//   kAvx512:   hand-written AVX-512 (function-level target attributes only, chosen at run time
//              when the CPU has AVX-512F/VL/DQ, and BF16 / VNNI for those precisions; the rest
//              of the project keeps its global flags),
//   kSimd128:  WebAssembly SIMD128 matrix products at every precision (the build for the web,
//              web/wasm, compiles with -msimd128; attention and LayerNorm, a few percent of a
//              step there, stay portable),
//   kPortable: Eigen products and plain loops, compiled with the project's default flags.
// Matrix products run at one of three weight precisions (Precision, docs/runtime.md). Nothing
// here allocates, except the bf16 / int8 products' per-thread buffer of converted activations,
// which grows to the widest product a thread has run (so not after a stream's first frame).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace ap {
namespace kernels {

enum class Isa { kPortable, kAvx512, kSimd128 };

// The precision of a matrix product (docs/runtime.md, "Precisions"):
//   kF32:  float32 weights and activations (the reference);
//   kBF16: weights and each row of activations rounded to bfloat16 (nearest even), products
//          summed in float32 in pairs (AVX512-BF16 vdpbf16ps);
//   kInt8: weights int8 with one scale per output column (max |w| / 127), each row of
//          activations int8 with its own scale (max |x| / 127, computed per call), products
//          summed exactly in int32 (AVX512-VNNI vpdpbusd), then scaled back to float32.
enum class Precision { kF32, kBF16, kInt8 };
const char* PrecisionName(Precision p);  // "f32", "bf16", "int8"
// Parses a PrecisionName; false for anything else.
bool ParsePrecision(const std::string& name, Precision* out);
// Whether this CPU runs `p` with its own instructions (the portable loops run it otherwise, and
// much slower than float32); in the WebAssembly build, every precision (SIMD128).
bool HasFastPrecision(Precision p);

// The fastest implementation this CPU runs (kSimd128 in the WebAssembly build, which has no
// other fast one).
Isa BestIsa();
// The implementation newly packed weights use: BestIsa() unless overridden (tests, benchmarks).
Isa DefaultIsa();
// Throws ap::Error when the CPU cannot run `isa`.
void SetDefaultIsa(Isa isa);
const char* IsaName(Isa isa);

// 64-byte aligned, zero-initialised memory (throws ap::Error when out of memory).
void* AlignedZeroAlloc(std::size_t bytes);
void AlignedFree(void* p);

// A zero-initialised array of a trivial type, aligned to 64 bytes.
template <typename T>
class AlignedArray {
 public:
  AlignedArray() = default;
  explicit AlignedArray(std::size_t n) { Resize(n); }
  void Resize(std::size_t n) {
    p_.reset(n ? static_cast<T*>(AlignedZeroAlloc(n * sizeof(T))) : nullptr);
    n_ = n;
  }
  T* data() { return p_.get(); }
  const T* data() const { return p_.get(); }
  std::size_t size() const { return n_; }

 private:
  struct Free {
    void operator()(T* p) const { AlignedFree(p); }
  };
  std::unique_ptr<T[], Free> p_;
  std::size_t n_ = 0;
};
using AlignedFloats = AlignedArray<float>;

// A Linear layer's weight W [n, k] (PyTorch layout: y = x W^T + b) and bias [n], stored for
// one implementation and precision:
//   kF32, kAvx512 / kSimd128: W^T in panels of 16 output columns, [ceil(n/16)][k][16]
//     (zero-padded);
//   kF32, kPortable: W row-major for Eigen;
//   kBF16 (both): [ceil(n/16)][ceil(k/2)][16][2] bfloat16, pairs of k side by side;
//   kInt8 (both): [ceil(n/16)][ceil(k/4)][16][4] int8, quadruples of k side by side, with the
//     columns' scales and 128 x their sums (the unsigned-activation offset, see Linear).
// kBF16 / kInt8 use kAvx512 only where the CPU has AVX512-BF16 / AVX512-VNNI; kInt8 keeps
// float32 for k > 65536 (an int32 sum of more products could overflow).
class PackedLinear {
 public:
  static constexpr int kPanel = 16;
  static constexpr int kMaxInt8K = 65536;
  void Pack(const float* w, const float* bias, int n, int k, Isa isa,
            Precision precision = Precision::kF32);
  int n() const { return n_; }
  int k() const { return k_; }
  Isa isa() const { return isa_; }
  Precision precision() const { return precision_; }
  const float* w() const { return w_.data(); }
  const float* bias() const { return bias_.data(); }
  const std::uint16_t* w_bf16() const { return wb_.data(); }
  const std::int8_t* w_int8() const { return wq_.data(); }
  const float* scales() const { return scale_.data(); }         // kInt8: [n] (padded)
  const std::int32_t* offsets() const { return comp_.data(); }  // kInt8: 128 sum_l Wq[j, l]

 private:
  Isa isa_ = Isa::kPortable;
  Precision precision_ = Precision::kF32;
  int n_ = 0, k_ = 0;
  AlignedFloats w_, bias_, scale_;
  AlignedArray<std::uint16_t> wb_;
  AlignedArray<std::int8_t> wq_;
  AlignedArray<std::int32_t> comp_;
};

// C[i, j] = sum_l A[i, l] W[j, l] + b[j] (+ R[i, j] when r is not null), then ReLU when asked;
// rows i < m, columns j < w.n(). Row strides lda, ldc, ldr in floats. R may equal C, A may not.
// Each row's result depends on that row alone (not on m or the other rows) on the AVX-512 and
// SIMD128 paths and at kBF16 / kInt8 on all: batching rows changes no bit there. (kF32 portable
// is Eigen's, whose summation order may differ between one row and many.) At kBF16 / kInt8 the
// SIMD128 products are the portable ones bit for bit.
void Linear(const float* a, int lda, int m, const PackedLinear& w, float* c, int ldc,
            const float* r, int ldr, bool relu);

// Multi-head scaled dot-product attention, heads of head_dim columns side by side:
// O[i, h] = softmax_j(Q[i, h] . K[j, h] / sqrt(head_dim)) V[j, h] over the visible keys j:
// all tk keys when causal_offset < 0, else keys j <= i + causal_offset.
// `scratch` holds AttentionScratchFloats(tk, head_dim) floats.
std::size_t AttentionScratchFloats(int tk, int head_dim);
void Attention(Isa isa, const float* q, int ldq, int tq, const float* k, int ldk, const float* v,
               int ldv, int tk, int heads, int head_dim, int causal_offset, float* o, int ldo,
               float* scratch);

// The same for one query over keys kept transposed, as a stream's layer cache keeps them: key j
// of column c at kt[c * ldkt + j], for j < tk <= ldkt; ldkt a multiple of 16 and kt 64-byte
// aligned (it reads whole blocks of 16 keys). V is [tk, ldv] row-major, q and o one row each.
// `scratch` holds CachedAttentionScratchFloats(ldkt, head_dim) floats, 64-byte aligned.
std::size_t CachedAttentionScratchFloats(int ldkt, int head_dim);
void CachedAttention(Isa isa, const float* q, const float* kt, int ldkt, const float* v, int ldv,
                     int tk, int heads, int head_dim, float* o, float* scratch);

// Row-wise LayerNorm in place (biased variance, as torch): x = (x - mean) / sqrt(var + eps) g + b.
void LayerNorm(Isa isa, float* x, int ld, int m, int d, const float* gamma, const float* beta,
               float eps);

}  // namespace kernels
}  // namespace ap
