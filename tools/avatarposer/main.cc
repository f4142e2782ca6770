// avatarposer: the command-line tool. Subcommands live in cmd_*.cc and register themselves.
#include <algorithm>
#include <csignal>
#include <iostream>
#include <map>

#include "command.h"
#include "core/error.h"

namespace ap::tool {
std::vector<Command>& Commands() {
  static std::vector<Command> commands;
  return commands;
}
}  // namespace ap::tool

int main(int argc, char** argv) {
  using namespace ap::tool;
  // A write past `ulimit -f` then fails with EFBIG, which the writers report (and clean up
  // after), instead of the process dying of SIGXFSZ with a temporary file left behind.
  std::signal(SIGXFSZ, SIG_IGN);
  // Named, so usage lines say "avatarposer", not the path it was started by.
  CLI::App app{"avatarposer: full-body pose from a headset and two controllers (AvatarPoser)",
               "avatarposer"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("avatarposer 0.1.0"));
  auto& commands = Commands();
  std::sort(commands.begin(), commands.end(),
            [](const Command& a, const Command& b) { return a.name < b.name; });
  std::map<CLI::App*, Action> actions;
  for (const Command& c : commands) {
    CLI::App* sub = app.add_subcommand(c.name, c.description);
    actions[sub] = c.setup(*sub);
  }
  const auto known = [&](const char* name) {
    for (const Command& c : commands)
      if (c.name == name) return true;
    return false;
  };
  if (argc > 1 && argv[1][0] != '-' && !known(argv[1])) {
    std::string names;
    for (const Command& c : commands) names += (names.empty() ? "" : ", ") + c.name;
    std::cerr << "avatarposer: unknown subcommand '" << ap::Printable(argv[1])
              << "' (one of: " << names << ")\nRun with --help for more information.\n";
    return 2;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::RequiredError& e) {
    // CLI11 checks required options before it looks for unknown ones: name an unknown argument
    // first ("run --bogus" is about --bogus, not the missing --input).
    for (CLI::App* sub : app.get_subcommands()) {
      const std::vector<std::string> extra = sub->remaining();
      if (!extra.empty()) return app.exit(CLI::ExtrasError(extra)) == 0 ? 0 : 2;
    }
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  for (auto& [sub, action] : actions) {
    if (!sub->parsed()) continue;
    try {
      return action();
    } catch (const UsageError& e) {
      std::cerr << "avatarposer " << sub->get_name() << ": " << e.what()
                << "\nRun with --help for more information.\n";
      return 2;
    } catch (const ap::Error& e) {
      std::cerr << "avatarposer " << sub->get_name() << ": error: " << e.what() << "\n";
      return 1;
    } catch (const std::exception& e) {
      std::cerr << "avatarposer " << sub->get_name() << ": internal error: " << e.what() << "\n";
      return 1;
    }
  }
  return 2;
}
