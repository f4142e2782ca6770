// Text to double for the runtime's parsers (tracking CSV, smoothing settings) through fast_float
// (header-only, Debian's libfast-float-dev): the same numbers as std::from_chars, which
// emscripten's libc++ lacks for floating point, on native and WebAssembly builds alike.
#pragma once

#include <fast_float/fast_float.h>

#include <cmath>
#include <string_view>
#include <system_error>

namespace ap {

// Whether the whole of `s` is a number (std::from_chars' general format: no leading '+', "inf"
// and "nan" spelled out) within double's range; the value in *out. A finite decimal beyond the
// range (1e400, or 1e-400 rounding to zero) is rejected, as std::from_chars does: fast_float
// itself returns infinity or zero there.
inline bool ParseDouble(std::string_view s, double* out) {
  const char* end = s.data() + s.size();
  const auto r = fast_float::from_chars(s.data(), end, *out);
  if (r.ec != std::errc() || r.ptr != end) return false;
  const std::size_t lead = s.front() == '-' ? 1 : 0;
  const char c = s[lead];
  const bool literal = !(c == '.' || (c >= '0' && c <= '9'));  // inf, infinity, nan
  if (literal) return true;
  if (std::isinf(*out)) return false;
  if (*out == 0)  // zero from a nonzero mantissa: underflow
    for (std::size_t i = lead; i < s.size() && s[i] != 'e' && s[i] != 'E'; ++i)
      if (s[i] >= '1' && s[i] <= '9') return false;
  return true;
}

}  // namespace ap
