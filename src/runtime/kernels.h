// Single-core float32 kernels of the runtime network (network.h): matrix products against
// pre-packed weights with a fused bias / residual / ReLU epilogue, multi-head attention with a
// fused softmax, and LayerNorm. Two implementations, chosen when the weights are packed:
//   kAvx512:   hand-written AVX-512 (function-level target attributes only, chosen at run time
//              when the CPU has AVX-512F/VL/DQ; the rest of the project keeps its global flags),
//   kPortable: Eigen products and plain loops, compiled with the project's default flags.
// Nothing here allocates: callers own every buffer.
#pragma once

#include <cstddef>
#include <memory>

namespace ap {
namespace kernels {

enum class Isa { kPortable, kAvx512 };

// The fastest implementation this CPU runs.
Isa BestIsa();
// The implementation newly packed weights use: BestIsa() unless overridden (tests, benchmarks).
Isa DefaultIsa();
// Throws ap::Error when the CPU cannot run `isa`.
void SetDefaultIsa(Isa isa);
const char* IsaName(Isa isa);

// A zero-initialised float array aligned to 64 bytes.
class AlignedFloats {
 public:
  AlignedFloats() = default;
  explicit AlignedFloats(std::size_t n) { Resize(n); }
  void Resize(std::size_t n);
  float* data() { return p_.get(); }
  const float* data() const { return p_.get(); }
  std::size_t size() const { return n_; }

 private:
  struct Free {
    void operator()(float* p) const;
  };
  std::unique_ptr<float[], Free> p_;
  std::size_t n_ = 0;
};

// A Linear layer's weight W [n, k] (PyTorch layout: y = x W^T + b) and bias [n], stored for
// one implementation: kAvx512 packs W^T in panels of 16 output columns, [ceil(n/16)][k][16]
// (zero-padded); kPortable keeps W row-major for Eigen.
class PackedLinear {
 public:
  static constexpr int kPanel = 16;
  void Pack(const float* w, const float* bias, int n, int k, Isa isa);
  int n() const { return n_; }
  int k() const { return k_; }
  Isa isa() const { return isa_; }
  const float* w() const { return w_.data(); }
  const float* bias() const { return bias_.data(); }

 private:
  Isa isa_ = Isa::kPortable;
  int n_ = 0, k_ = 0;
  AlignedFloats w_, bias_;
};

// C[i, j] = sum_l A[i, l] W[j, l] + b[j] (+ R[i, j] when r is not null), then ReLU when asked;
// rows i < m, columns j < w.n(). Row strides lda, ldc, ldr in floats. R may equal C.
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

// Row-wise LayerNorm in place (biased variance, as torch): x = (x - mean) / sqrt(var + eps) g + b.
void LayerNorm(Isa isa, float* x, int ld, int m, int d, const float* gamma, const float* beta,
               float eps);

}  // namespace kernels
}  // namespace ap
