// Test helper: runs a shell command and returns its exit code, stdout and stderr (for the tests
// that run the built binaries, scripts and external tools such as the glTF validator).
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

#include "file_fixtures.h"

namespace ap::test {

struct CommandResult {
  int exit_code = -1;  // the shell's exit status; -1 when it did not start or died of a signal
  std::string output;  // stdout (with stderr where the command says 2>&1)
  std::string error;   // stderr (what the command does not redirect itself)
};

// Runs `cmd` with /bin/sh, as written (its own redirections and ulimits apply inside it).
inline CommandResult RunCommand(const std::string& cmd) {
  const TempDir dir("ap_command");
  const std::string err_file = dir / "stderr";
  CommandResult r;
  FILE* p = ::popen(("(" + cmd + "\n) 2>'" + err_file + "'").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.output.append(buf, n);
  const int status = ::pclose(p);
  r.exit_code = status != -1 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.error = Slurp(err_file);
  return r;
}

}  // namespace ap::test
