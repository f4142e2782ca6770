// libFuzzer target for the prepared-dataset reader (.apds, docs/dataset-format.md): any bytes
// either load or throw ap::Error, and every sequence of a loaded file lies inside its data
// (each value is read, so AddressSanitizer sees a view that points outside the buffer).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "core/error.h"
#include "offline/dataset.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  std::shared_ptr<const ap::Dataset> ds;
  try {
    ds = ap::Dataset::Read(in, "fuzz.apds");
  } catch (const ap::Error&) {
    return 0;
  }
  const std::size_t D = static_cast<std::size_t>(ds->feature_dim());
  for (std::size_t i = 0; i < ds->size(); ++i) {
    const ap::SequenceView& v = (*ds)[i];
    if (v.frames == 0) std::abort();  // the reader refuses empty sequences
    const std::pair<const float*, std::size_t> arrays[] = {{v.features, D},   {v.targets, 132},
                                                           {v.local_aa, 66},  {v.root, 3},
                                                           {v.positions, 66}, {v.head, 12}};
    for (const auto& [p, width] : arrays)
      for (std::size_t k = 0; k < v.frames * width; ++k)
        if (!std::isfinite(p[k])) std::abort();  // the reader refuses non-finite values
  }
  return 0;
}
