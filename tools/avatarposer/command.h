// Subcommand registry of the avatarposer tool. A cmd_*.cc file defines one subcommand:
//   static ap::tool::Registration reg("inspect", "Print a motion file's skeleton and timing",
//                                      [](CLI::App& app) { ...; return [=] { ...; return 0; }; });
// The setup function adds options to `app` and returns the action, whose result is the exit
// code (0 success, 1 bad input or failure, 2 usage error).
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace ap::tool {

using Action = std::function<int()>;
using Setup = std::function<Action(CLI::App&)>;

struct Command {
  std::string name, description;
  Setup setup;
};

std::vector<Command>& Commands();

struct Registration {
  Registration(std::string name, std::string description, Setup setup) {
    Commands().push_back({std::move(name), std::move(description), std::move(setup)});
  }
};

}  // namespace ap::tool
