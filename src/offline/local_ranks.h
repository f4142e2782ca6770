// `avatarposer train --nproc N`: starts the N ranks of a data-parallel run on this machine, as
// torchrun does, and watches them (docs/training.md "Several processes"). Torch-free.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace ap {

// Runs `args` (a command and its arguments; the command is looked up as execv does, so give a
// path) as `nproc` processes, each with torchrun's variables: RANK and LOCAL_RANK 0..nproc-1,
// WORLD_SIZE nproc, MASTER_ADDR 127.0.0.1 and MASTER_PORT a free port. Waits for all of them.
// When one fails (non-zero exit or a signal) the others get SIGTERM, then SIGKILL after
// `grace_s`. A SIGINT or SIGTERM to this process is passed on to them. Returns 0 when every rank
// succeeded, else 1 after printing which rank failed and how to stderr.
int RunLocalRanks(const std::vector<std::string>& args, int nproc, double grace_s = 10);

// This process's environment ("KEY=VALUE" strings) with the variables of `set` set (replacing
// any with the same name): built before a fork, so that the child only has to execve it
// (setenv after fork in a threaded process can deadlock on a lock held by another thread).
std::vector<std::string> EnvironmentWith(
    const std::vector<std::pair<std::string, std::string>>& set);

// The cores this process may run on (its CPU affinity, what `nproc` prints), at least 1.
int AvailableCores();

// run.threads of each of `nproc` ranks on this machine where the config does not give it: the
// available cores shared among them, at least 1 each.
int DefaultRankThreads(int nproc);

// A TCP port on 127.0.0.1 that is free now (the kernel's pick for port 0): MASTER_PORT.
int FreeLoopbackPort();

}  // namespace ap
