// avatarposer seal: stores a weights file's self-check (docs/weights-format.md), the network's
// outputs on a fixed probe window that every load compares against. Exports are sealed already;
// this is for a file whose metadata was edited on purpose, or one converted by another tool.
//   avatarposer seal MODEL [--out OUT]
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "core/error.h"
#include "runtime/network.h"

namespace {

struct Args {
  std::string model, out;
};

ap::tool::Registration reg(
    "seal", "Store a weights file's self-check (after editing its metadata on purpose)",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      app.add_option("model", a->model, "weights file (.safetensors)")->required();
      app.add_option("--out", a->out, "write the sealed file here (default: MODEL itself)");
      return [a] {
        const std::string out = a->out.empty() ? a->model : a->out;
        ap::RewriteWeights(a->model, out);
        const ap::PoseNetwork net = ap::PoseNetwork::Load(out);  // verifies the new seal
        std::printf("sealed %s: %s, self-check of %d outputs\n", out.c_str(),
                    net.config().variant.c_str(), net.output_dim());
        return 0;
      };
    });

}  // namespace
