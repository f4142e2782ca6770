// The one exception type of the project: a message that says what is wrong and where
// (file and line for parsers). The C API turns it into an error string; nothing else throws.
#pragma once

#include <stdexcept>
#include <string>

namespace ap {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace ap
