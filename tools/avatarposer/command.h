// Subcommand registry of the avatarposer tool. A cmd_*.cc file defines one subcommand:
//   static ap::tool::Registration reg("inspect", "Print a motion file's skeleton and timing",
//                                      [](CLI::App& app) { ...; return [=] { ...; return 0; }; });
// The setup function adds options to `app` and returns the action, whose result is the exit
// code: 0 success, 1 bad input (a file missing or malformed) or failure, 2 usage (an unknown
// flag or subcommand, a missing or bad value: CLI11's errors and UsageError).
#pragma once

#include <unistd.h>
#include <CLI/CLI.hpp>

#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include "core/error.h"

namespace ap::tool {

// A flag's value that the action finds wrong ("--ik must be on, off, ..."): exit code 2.
struct UsageError : Error {
  using Error::Error;
};

// The last component of a path ("a/b/take.bvh" -> "take.bvh").
inline std::string BaseName(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

// This program's own path (/proc/self/exe): the trainer and the installed models sit beside it.
inline std::string SelfPath() {
  char buf[4096];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) throw Error("cannot find this program's path (/proc/self/exe)");
  return std::string(buf, static_cast<std::size_t>(n));
}

// A number as a person reads it: 6 significant digits (1e+300, not 300 digits).
inline std::string Readable(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

using Action = std::function<int()>;
using Setup = std::function<Action(CLI::App&)>;

struct Command {
  std::string name, description;
  Setup setup;
};

std::vector<Command>& Commands();

// CLI::Range that also refuses NaN (CLI::Range lets it through: every comparison with NaN is
// false). Use it for every numeric option with limits.
inline CLI::Validator FiniteRange(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& in) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(in, v) || !(v >= lo && v <= hi))
          return "Value " + in + " not in range [" + Readable(lo) + " - " + Readable(hi) + "]";
        return std::string();
      },
      "FLOAT in [" + Readable(lo) + " - " + Readable(hi) + "]", "FINITE_RANGE");
}

struct Registration {
  Registration(std::string name, std::string description, Setup setup) {
    Commands().push_back({std::move(name), std::move(description), std::move(setup)});
  }
};

}  // namespace ap::tool
