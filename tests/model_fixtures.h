// Test helpers shared by the runtime, offline and trainer tests: the small network architectures
// they build (with random weights, or trained a few steps), as ModelArch values that make either
// a runtime NetworkConfig or a trainer ModelConfig.
#pragma once

#include "runtime/model_arch.h"

namespace ap::test {

// An architecture of these sizes (the ablation flags and latent_dim at their defaults).
inline ModelArch SizedArch(Variant variant, int input_dim, int d_model, int layers, int heads,
                           int ff, int stabilizer_hidden, int decoder_hidden, int window) {
  ModelArch a;
  a.variant = variant;
  a.input_dim = input_dim;
  a.d_model = d_model;
  a.layers = layers;
  a.heads = heads;
  a.ff = ff;
  a.stabilizer_hidden = stabilizer_hidden;
  a.decoder_hidden = decoder_hidden;
  a.window = window;
  return a;
}

// The sizes below in SizedArch's order: input_dim, d_model, layers, heads, ff, stabilizer_hidden,
// decoder_hidden, window.

// The tiny one: one layer of width 8 with two heads, a 4-frame window (three trackers): fast
// under any sanitizer.
inline ModelArch TinyArch(Variant v) { return SizedArch(v, 54, 8, 1, 2, 8, 8, 8, 4); }

// The small one: the paper's shape (two layers, several heads, heads with a hidden layer of
// their own) at width 32 and a 12-frame window (three trackers): trains, runs and compares
// against libtorch in seconds.
inline ModelArch SmallArch(Variant v) { return SizedArch(v, 54, 32, 2, 4, 64, 32, 32, 12); }

// The odd one: sizes that are not multiples of 16 (7 inputs, 3 heads of 8), to exercise every
// kernel tail.
inline ModelArch OddArch(Variant v) { return SizedArch(v, 7, 24, 2, 3, 40, 20, 12, 9); }

// A runtime NetworkConfig or trainer ModelConfig of architecture `arch`, its other fields at
// their defaults.
template <class Config>
Config WithArch(const ModelArch& arch) {
  Config c;
  static_cast<ModelArch&>(c) = arch;
  return c;
}

}  // namespace ap::test
