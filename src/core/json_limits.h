// JSON headers of input containers (.safetensors, .glb / .gltf, .apds) parsed with a bound on
// their number of values: a parsed value takes 16 bytes or more, so a header of "[0,0,0,...]"
// would take 8 times its size in memory (docs/formats.md, "Input limits").
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "core/error.h"

namespace ap {

// Our headers hold hundreds (weights, .glb) to about 70,000 (an .apds of every AMASS take).
inline constexpr std::uint64_t kMaxJsonValues = std::uint64_t(1) << 20;

// nlohmann::json::parse of [begin, end) without exceptions (text that is not JSON gives a
// discarded value), counting the values as they are parsed: past kMaxJsonValues it throws
// ap::Error naming `where`.
template <typename It>
nlohmann::json ParseJsonBounded(It begin, It end, const std::string& where) {
  std::uint64_t values = 0;
  using Event = nlohmann::json::parse_event_t;
  return nlohmann::json::parse(
      begin, end,
      [&](int, Event e, nlohmann::json&) {
        if ((e == Event::value || e == Event::object_start || e == Event::array_start) &&
            ++values > kMaxJsonValues)
          throw Error(where + ": the JSON header holds more than " +
                      std::to_string(kMaxJsonValues) + " values");
        return true;
      },
      false);
}

}  // namespace ap
