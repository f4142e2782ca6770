// libFuzzer target for the .npy parser (and, for inputs that look like zips, the .npz reader via
// an in-memory libzip source). Every parsed array must convert, re-serialise and parse back to
// the same array.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "core/error.h"
#include "io/npy.h"

namespace {

void Exercise(const ap::NpyArray& a) {
  if (a.is_string()) {
    (void)a.ToStrings();
  } else {
    (void)a.ToDoubles();
  }
  const std::string bytes = ap::SerializeNpy(a);
  const ap::NpyArray b = ap::ParseNpy(bytes.data(), bytes.size(), "reparse");
  if (b.type != a.type || b.itemsize != a.itemsize || b.shape != a.shape ||
      b.fortran_order != a.fortran_order || b.data != a.data)
    std::abort();  // the writer and the reader disagree
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    Exercise(ap::ParseNpy(data, size, "fuzz"));
  } catch (const ap::Error&) {
  }
  if (size >= 2 && data[0] == 'P' && data[1] == 'K') {
    try {
      for (const auto& kv : ap::ParseNpz(data, size, "fuzz.npz", std::size_t(1) << 24))
        Exercise(kv.second);
    } catch (const ap::Error&) {
    }
  }
  return 0;
}
