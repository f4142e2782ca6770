// libFuzzer target for the trainer's configuration (docs/training.md): any JSON text (and a
// "--set" taken from the input's first line) either gives a configuration that validates and
// round-trips through ToJson, or throws ap::Error.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/error.h"
#include "offline/train/trainer.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const std::size_t nl = input.find('\n');
  std::vector<std::string> sets;
  std::string json = input;
  if (nl != std::string::npos && input.rfind("set ", 0) == 0) {
    sets.push_back(input.substr(4, nl - 4));
    json = input.substr(nl + 1);
  }
  try {
    const ap::TrainConfig c = ap::TrainConfig::FromJson(json, sets, "fuzz.json");
    c.Validate();
    const ap::TrainConfig again = ap::TrainConfig::FromJson(c.ToJson(), {}, "again");
    if (again.ToJson() != c.ToJson()) std::abort();  // ToJson must say everything FromJson reads
  } catch (const ap::Error&) {
  }
  return 0;
}
