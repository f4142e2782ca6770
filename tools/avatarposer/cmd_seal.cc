// avatarposer seal: stores a weights file's self-check (docs/weights-format.md), the network's
// outputs on a fixed probe window that every load compares against. Exports are sealed already;
// this is for a file whose metadata was edited on purpose, or one converted by another tool,
// and to record the precision a file's accuracy was validated at (metadata "precision", the
// runtime's default for it; docs/runtime.md "Precisions").
//   avatarposer seal MODEL [--out OUT] [--precision f32|bf16|int8]
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "core/error.h"
#include "runtime/network.h"
#include "runtime/weights_metadata.h"

namespace {

struct Args {
  std::string model, out, precision;
};

ap::tool::Registration reg(
    "seal", "Store a weights file's self-check (after editing its metadata on purpose)",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      app.add_option("model", a->model, "weights file (.safetensors)")->required();
      app.add_option("--out", a->out, "write the sealed file here (default: MODEL itself)");
      app.add_option("--precision", a->precision,
                     "record the precision the file was validated at (f32, bf16 or int8): the "
                     "runtime's default for it where the CPU runs that precision fast")
          ->check(CLI::IsMember({"f32", "bf16", "int8"}));
      return [a] {
        ap::WeightsMetadata meta;
        ap::kernels::Precision precision = ap::kernels::Precision::kF32;
        if (ap::kernels::ParsePrecision(a->precision, &precision))  // "" when not given
          meta.insert(ap::PrecisionEntry(precision));
        const std::string out = a->out.empty() ? a->model : a->out;
        ap::RewriteWeights(a->model, out, meta);
        const ap::PoseNetwork net = ap::PoseNetwork::Load(out);  // verifies the new seal
        std::printf("sealed %s: %s, self-check of %d outputs, runs at %s here\n", out.c_str(),
                    ap::VariantName(net.config().variant), net.output_dim(),
                    ap::kernels::PrecisionName(net.precision()));
        return 0;
      };
    });

}  // namespace
