// The native side of make bench's WebAssembly comparison (scripts/bench.sh): the network step
// and the engine's frame of a weights file, as bench.mjs measures them in the module.
// Usage: web_network_step MODEL [STEPS]   prints "native network-step f32 0.052 ms" and so on.
#include <cstdio>
#include <exception>
#include <string>

#include "avatarposer/avatarposer.h"
#include "network_step.h"

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: web_network_step MODEL [STEPS]\n");
    return 2;
  }
  try {
    const int steps = argc == 3 ? std::stoi(argv[2]) : 1000;
    const struct {
      const char* name;
      ap::kernels::Precision p;
      int c;
    } precisions[] = {{"f32", ap::kernels::Precision::kF32, AP_PRECISION_F32},
                      {"int8", ap::kernels::Precision::kInt8, AP_PRECISION_INT8}};
    for (const auto& p : precisions)
      std::printf("native network-step %s %.3f ms\n", p.name,
                  1e3 * ap::web::TimeNetworkStep(argv[1], p.p, steps));
    for (const auto& p : precisions)
      std::printf("native engine-frame %s %.3f ms\n", p.name,
                  1e3 * ap::web::TimeEngineFrame(argv[1], p.c, steps));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "web_network_step: %s\n", e.what());
    return 1;
  }
  return 0;
}
