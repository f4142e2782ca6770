// Data-parallel training (offline/train/distributed.h, `avatarposer train --nproc`): ranks over
// Gloo on localhost give the run of one process on the same windows, resume on another world
// size, and end with an error, not a hang, when a rank dies or stops; --nproc shares the cores
// among the ranks; the real torchrun, and two ranks on two "machines" (network namespaces), give
// the losses of --nproc 2.
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../motion_fixtures.h"
#include "../run_command.h"
#include "core/safetensors.h"
#include "offline/local_ranks.h"
#include "offline/train/trainer.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const std::string kTool = std::string(AP_BIN_DIR) + "/avatarposer";
const std::string kTrainer = std::string(AP_BIN_DIR) + "/avatarposer-train";

// A small streaming model on synthetic data, without dropout (each rank draws its own masks, so
// only a dropout-free run can equal one process's).
fs::path WriteConfig(const fs::path& dir, int iterations, int batch) {
  const fs::path p = dir / "config.json";
  std::ofstream(p) << R"({"model": {"variant": "streaming", "d_model": 32, "layers": 2, "heads": 4,
  "ff": 64, "stabilizer_hidden": 32, "decoder_hidden": 32, "window": 12, "dropout": 0},
 "train": {"batch": )"
                   << batch << R"(, "iterations": )" << iterations << R"(, "lr": 2e-3},
 "run": {"threads": 1, "progress": false, "val_every": 1000, "val_windows": 64, "log_every": 1,
  "checkpoint_every": 3, "timeout_s": 20},
 "data": {"synthetic": true, "synthetic_sequences": 16, "synthetic_frames": 200}})";
  return p;
}

// Starts the tool with `args` and extra environment variables; stdout and stderr to `log`.
pid_t Spawn(const std::vector<std::string>& args, const std::map<std::string, std::string>& env,
            const fs::path& log) {
  const std::vector<std::string> environment =
      ap::EnvironmentWith(std::vector<std::pair<std::string, std::string>>(env.begin(), env.end()));
  std::vector<char*> envp;
  for (const std::string& e : environment) envp.push_back(const_cast<char*>(e.c_str()));
  envp.push_back(nullptr);
  std::vector<char*> argv{const_cast<char*>(kTool.c_str())};
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execve(kTool.c_str(), argv.data(), envp.data());
    ::_exit(127);
  }
  return pid;
}

// The exit status of `pid` within `seconds`, or -1 (then the process is killed).
int WaitFor(pid_t pid, double seconds) {
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<long>(seconds * 1000));
  while (Clock::now() < end) {
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  return -1;
}

int Train(const std::vector<std::string>& args, const fs::path& log) {
  return WaitFor(Spawn(args, {}, log), 300);
}

bool Succeeded(int status) { return status >= 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0; }

std::map<std::string, std::vector<float>> Weights(const fs::path& file) {
  ap::SafeTensors st = ap::SafeTensors::Load(file.string());
  std::map<std::string, std::vector<float>> m;
  for (const std::string& n : st.Names()) m[n] = st.Floats(n);
  return m;
}

double MaxDifference(const fs::path& a, const fs::path& b) {
  auto wa = Weights(a), wb = Weights(b);
  EXPECT_EQ(wa.size(), wb.size());
  double worst = 0;
  for (const auto& [name, v] : wa) {
    const std::vector<float>& w = wb[name];
    EXPECT_EQ(v.size(), w.size()) << name;
    for (std::size_t i = 0; i < std::min(v.size(), w.size()); ++i)
      worst = std::max(worst, static_cast<double>(std::abs(v[i] - w[i])));
  }
  return worst;
}

// Waits until the run's log has a row past the header.
bool WaitForLogRow(const fs::path& log_csv, double seconds) {
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<long>(seconds * 1000));
  while (Clock::now() < end) {
    const std::string s = ap::test::Slurp(log_csv);
    if (std::count(s.begin(), s.end(), '\n') >= 2) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// One step of 2 ranks x 16 windows moves every weight as one process's step on the same 32
// windows does (the issue's bar: within 1e-5); the ranks really draw different halves (a run
// whose ranks both drew the first half would be one process at batch 16, which differs).
TEST(DataParallel, TwoRanksMatchOneProcessOnTheSameWindows) {
  const ap::test::TempDir tmp("ap_ddp_match");
  const fs::path dir = tmp.path();
  const std::string cfg32 = WriteConfig(dir, 1, 32).string();
  const fs::path d16 = dir / "b16";
  fs::create_directories(d16);
  const std::string cfg16 = WriteConfig(d16, 1, 16).string();
  ASSERT_TRUE(Succeeded(
      Train({"train", "--config", cfg32, "--set", "run.out_dir=" + (dir / "one").string()},
            dir / "one.log")))
      << ap::test::Slurp(dir / "one.log");
  ASSERT_TRUE(Succeeded(Train({"train", "--config", cfg32, "--nproc", "2", "--set",
                               "run.out_dir=" + (dir / "two").string()},
                              dir / "two.log")))
      << ap::test::Slurp(dir / "two.log");
  ASSERT_TRUE(Succeeded(
      Train({"train", "--config", cfg16, "--set", "run.out_dir=" + (dir / "half").string()},
            dir / "half.log")))
      << ap::test::Slurp(dir / "half.log");
  const double same =
      MaxDifference(dir / "one" / "model.safetensors", dir / "two" / "model.safetensors");
  EXPECT_LE(same, 1e-5);
  EXPECT_GT(MaxDifference(dir / "half" / "model.safetensors", dir / "two" / "model.safetensors"),
            100 * same + 1e-5);
  const std::string log = ap::test::Slurp(dir / "two" / "log.csv");
  EXPECT_NE(log.find("world_size"), std::string::npos) << log;
  EXPECT_NE(log.find(",2,,,\n"), std::string::npos) << log;  // the log says the world size
  EXPECT_NE(ap::test::Slurp(dir / "two.log").find("world size 2"), std::string::npos);
}

// 3 steps on 2 ranks, then the other 3 on 1 process from the checkpoint: the run of 6 steps on
// 2 ranks without a stop (same effective batch, the same windows).
TEST(DataParallel, ResumeOnAnotherWorldSizeContinuesTheRun) {
  const ap::test::TempDir tmp("ap_ddp_resume");
  const fs::path dir = tmp.path();
  const std::string cfg = WriteConfig(dir, 6, 32).string();
  ASSERT_TRUE(Succeeded(Train({"train", "--config", cfg, "--nproc", "2", "--set",
                               "run.out_dir=" + (dir / "whole").string()},
                              dir / "whole.log")))
      << ap::test::Slurp(dir / "whole.log");
  const std::string split = "run.out_dir=" + (dir / "split").string();
  ASSERT_TRUE(Succeeded(Train(
      {"train", "--config", cfg, "--nproc", "2", "--set", split, "--set", "train.iterations=3"},
      dir / "first.log")))
      << ap::test::Slurp(dir / "first.log");
  EXPECT_NE(ap::test::Slurp(dir / "split" / "checkpoint" / "state.json").find("\"world_size\": 2"),
            std::string::npos);
  ASSERT_TRUE(Succeeded(Train({"train", "--config", cfg, "--set", split}, dir / "second.log")))
      << ap::test::Slurp(dir / "second.log");
  EXPECT_NE(ap::test::Slurp(dir / "second.log").find("trained iterations 3 -> 6"),
            std::string::npos)
      << ap::test::Slurp(dir / "second.log");
  EXPECT_LE(MaxDifference(dir / "whole" / "model.safetensors", dir / "split" / "model.safetensors"),
            1e-5);
}

// Rank 1 of a long run is killed (SIGKILL) or stopped (SIGSTOP, a hang): rank 0 exits with an
// error naming the failed collective, within run.timeout_s (20 s) and a margin, and the last
// checkpoint still exports.
void RankFailure(int sig) {
  const ap::test::TempDir tmp(sig == SIGKILL ? "ap_ddp_killed" : "ap_ddp_stopped");
  const fs::path dir = tmp.path();
  const std::string cfg = WriteConfig(dir, 1000000, 32).string();
  const std::string out = "run.out_dir=" + (dir / "run").string();
  const std::map<std::string, std::string> env = {
      {"WORLD_SIZE", "2"},
      {"MASTER_ADDR", "127.0.0.1"},
      {"MASTER_PORT", std::to_string(ap::FreeLoopbackPort())}};
  auto with_rank = [&](int r) {
    auto e = env;
    e["RANK"] = std::to_string(r);
    return e;
  };
  const pid_t r0 = Spawn({"train", "--config", cfg, "--set", out}, with_rank(0), dir / "r0.log");
  const pid_t r1 = Spawn({"train", "--config", cfg, "--set", out}, with_rank(1), dir / "r1.log");
  ASSERT_TRUE(WaitForLogRow(dir / "run" / "log.csv", 120)) << ap::test::Slurp(dir / "r0.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // past a checkpoint (every 3)
  ::kill(r1, sig);
  const auto t0 = Clock::now();
  const int status = WaitFor(r0, 60);
  const double took = std::chrono::duration<double>(Clock::now() - t0).count();
  ::kill(r1, SIGKILL);
  ::waitpid(r1, nullptr, 0);
  ASSERT_NE(status, -1) << "rank 0 still ran 60 s after rank 1 failed: "
                        << ap::test::Slurp(dir / "r0.log");
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1) << ap::test::Slurp(dir / "r0.log");
  const std::string err = ap::test::Slurp(dir / "r0.log");
  EXPECT_NE(err.find("rank 0 of 2"), std::string::npos) << err;
  EXPECT_NE(err.find("failed (a rank died, hung"), std::string::npos) << err;
  EXPECT_LT(took, 20 + 15) << err;
  const fs::path exported = dir / "last.safetensors";
  EXPECT_TRUE(Succeeded(Train(
      {"export", "--checkpoint", (dir / "run" / "checkpoint").string(), "--out", exported.string()},
      dir / "export.log")))
      << ap::test::Slurp(dir / "export.log");
  EXPECT_TRUE(fs::exists(exported));
}

TEST(DataParallel, AKilledRankEndsTheRunWithAnError) { RankFailure(SIGKILL); }
TEST(DataParallel, AStoppedRankEndsTheRunWithinTheTimeout) { RankFailure(SIGSTOP); }

// --nproc: when one rank fails, the launcher names it, stops the others and fails.
TEST(DataParallel, TheLauncherStopsTheRunWhenARankFails) {
  const ap::test::TempDir tmp("ap_ddp_launcher");
  const fs::path dir = tmp.path();
  const std::string cfg = WriteConfig(dir, 1000000, 32).string();
  const pid_t launcher = Spawn(
      {"train", "--config", cfg, "--nproc", "2", "--set", "run.out_dir=" + (dir / "run").string()},
      {}, dir / "launcher.log");
  ASSERT_TRUE(WaitForLogRow(dir / "run" / "log.csv", 120)) << ap::test::Slurp(dir / "launcher.log");
  // Rank 1: the launcher's child whose environment says RANK=1.
  pid_t rank1 = -1;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    const std::string stat = ap::test::Slurp(e.path() / "stat");
    const auto close = stat.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream rest(stat.substr(close + 2));
    char state = 0;
    int ppid = 0;
    rest >> state >> ppid;
    if (ppid != launcher) continue;
    const std::string environ = ap::test::Slurp(e.path() / "environ");
    if (environ.find(std::string("RANK=1") + '\0') != std::string::npos &&
        environ.find(std::string("LOCAL_RANK=1") + '\0') != std::string::npos)
      rank1 = std::stoi(name);
  }
  ASSERT_GT(rank1, 0);
  ::kill(rank1, SIGKILL);
  const int status = WaitFor(launcher, 60);
  ASSERT_NE(status, -1) << ap::test::Slurp(dir / "launcher.log");
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1);
  EXPECT_NE(ap::test::Slurp(dir / "launcher.log").find("rank 1 was killed by signal 9"),
            std::string::npos)
      << ap::test::Slurp(dir / "launcher.log");
}

// Misuse: a batch the ranks cannot share, half of torchrun's variables, --nproc inside a rank.
TEST(DataParallel, MisuseIsAClearError) {
  const ap::test::TempDir tmp("ap_ddp_misuse");
  const fs::path dir = tmp.path();
  const std::string cfg = WriteConfig(dir, 1, 32).string();
  const std::string out = "run.out_dir=" + (dir / "run").string();
  EXPECT_FALSE(Succeeded(
      Train({"train", "--config", cfg, "--nproc", "3", "--set", out}, dir / "three.log")));
  EXPECT_NE(ap::test::Slurp(dir / "three.log").find("not divisible by the world size 3"),
            std::string::npos)
      << ap::test::Slurp(dir / "three.log");
  EXPECT_FALSE(Succeeded(WaitFor(
      Spawn({"train", "--config", cfg, "--set", out}, {{"RANK", "0"}}, dir / "half.log"), 60)));
  EXPECT_NE(ap::test::Slurp(dir / "half.log").find("RANK and WORLD_SIZE must be set together"),
            std::string::npos)
      << ap::test::Slurp(dir / "half.log");
  EXPECT_FALSE(Succeeded(WaitFor(Spawn({"train", "--config", cfg, "--nproc", "2", "--set", out},
                                       {{"RANK", "0"}, {"WORLD_SIZE", "2"}}, dir / "nested.log"),
                                 60)));
  EXPECT_NE(ap::test::Slurp(dir / "nested.log").find("already a rank"), std::string::npos)
      << ap::test::Slurp(dir / "nested.log");
}

// The run.threads a finished run used (its last checkpoint's config).
int RunThreads(const fs::path& out_dir) {
  return ap::TrainConfig::FromFile((out_dir / "checkpoint" / "config.json").string()).run.threads;
}

// --nproc N: each rank gets the cores / N threads (at least 1) where neither the config nor a
// --set gives run.threads (the default of 2 per rank oversubscribes a small machine).
TEST(DataParallel, NprocSharesTheCoresUnlessRunThreadsIsGiven) {
  const ap::test::TempDir tmp("ap_ddp_threads");
  const fs::path dir = tmp.path();
  const fs::path with = WriteConfig(dir, 1, 32), without = dir / "no-threads.json";
  std::string text = ap::test::Slurp(with);
  const std::string threads = "\"threads\": 1, ";
  ASSERT_NE(text.find(threads), std::string::npos);
  std::ofstream(without) << text.erase(text.find(threads), threads.size());
  EXPECT_TRUE(ap::TrainConfig::Gives(with.string(), {}, "run.threads"));
  EXPECT_FALSE(ap::TrainConfig::Gives(without.string(), {}, "run.threads"));
  EXPECT_TRUE(ap::TrainConfig::Gives(without.string(), {"run.threads=3"}, "run.threads"));
  EXPECT_FALSE(ap::TrainConfig::Gives(without.string(), {"run.threadsx=3"}, "run.threads"));

  cpu_set_t set;
  CPU_ZERO(&set);
  ASSERT_EQ(::sched_getaffinity(0, sizeof set, &set), 0);
  const int cores = CPU_COUNT(&set);
  ASSERT_TRUE(Succeeded(Train({"train", "--config", without.string(), "--nproc", "2", "--set",
                               "run.out_dir=" + (dir / "shared").string()},
                              dir / "shared.log")))
      << ap::test::Slurp(dir / "shared.log");
  EXPECT_EQ(RunThreads(dir / "shared"), std::max(1, cores / 2)) << cores << " cores";
  ASSERT_TRUE(Succeeded(Train({"train", "--config", without.string(), "--nproc", "2", "--set",
                               "run.threads=3", "--set", "run.out_dir=" + (dir / "set").string()},
                              dir / "set.log")))
      << ap::test::Slurp(dir / "set.log");
  EXPECT_EQ(RunThreads(dir / "set"), 3);
}

// Each logged iteration's losses (loss, loss_ori, loss_rot, loss_fk) in a run's log.csv.
std::vector<std::vector<double>> Losses(const fs::path& out_dir) {
  std::istringstream in(ap::test::Slurp(out_dir / "log.csv"));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line.rfind("iteration,wall_s,loss,loss_ori,loss_rot,loss_fk,", 0), 0u) << line;
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::istringstream fields(line);
    for (std::string x; std::getline(fields, x, ',');) f.push_back(x);
    if (f.size() < 6) continue;
    rows.push_back({std::stod(f[2]), std::stod(f[3]), std::stod(f[4]), std::stod(f[5])});
  }
  return rows;
}

// The largest difference between two runs' logged losses (both must log every iteration).
double LossDifference(const fs::path& a, const fs::path& b, std::size_t iterations) {
  const auto la = Losses(a), lb = Losses(b);
  EXPECT_EQ(la.size(), iterations);
  EXPECT_EQ(lb.size(), iterations);
  double worst = 0;
  for (std::size_t i = 0; i < std::min(la.size(), lb.size()); ++i)
    for (std::size_t k = 0; k < 4; ++k) worst = std::max(worst, std::abs(la[i][k] - lb[i][k]));
  return worst;
}

// The reference: 3 iterations of --nproc 2 into dir/nproc.
void TrainWithNproc(const std::string& cfg, const fs::path& dir) {
  ASSERT_TRUE(Succeeded(Train({"train", "--config", cfg, "--nproc", "2", "--set",
                               "run.out_dir=" + (dir / "nproc").string()},
                              dir / "nproc.log")))
      << ap::test::Slurp(dir / "nproc.log");
}

// The python3 whose torch has torchrun (torch.distributed.run), or "". Debian's python3-torch is
// /usr/bin/python3's; another python3 first on the PATH may not have it.
std::string TorchrunPython() {
  for (const char* py : {"/usr/bin/python3", "python3"})
    if (ap::test::RunCommand(std::string(py) + " -c 'import torch.distributed.run' 2>/dev/null")
            .exit_code == 0)
      return py;
  return "";
}

// The real torchrun (python3 -m torch.distributed.run, static rendezvous: its agent serves the
// store) starting avatarposer-train on 2 ranks: the losses of --nproc 2.
TEST(DataParallel, TorchrunGivesTheLossesOfNproc) {
  const std::string python = TorchrunPython();
  if (python.empty())
    GTEST_SKIP() << "torchrun is missing: no python3 imports torch.distributed.run "
                    "(scripts/install-deps.sh installs python3-torch)";
  const ap::test::TempDir tmp("ap_ddp_torchrun");
  const fs::path dir = tmp.path();
  const std::string cfg = WriteConfig(dir, 3, 32).string();
  TrainWithNproc(cfg, dir);
  // --redirects/--tee 2 (stderr): Debian 12's torchrun (torch 1.13 on Python 3.11) fails on its
  // default 0, which Python 3.11's Flag iteration no longer yields.
  const ap::test::CommandResult r = ap::test::RunCommand(
      python + " -m torch.distributed.run --nproc_per_node 2 --master_addr 127.0.0.1" +
      " --master_port " + std::to_string(ap::FreeLoopbackPort()) +
      " --redirects 2 --tee 2 --log_dir '" + (dir / "torchrun-logs").string() + "' --no_python '" +
      kTrainer + "' train --config '" + cfg +
      "' --set 'run.out_dir=" + (dir / "torchrun").string() + "' 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(
      ap::test::Slurp(dir / "torchrun" / "checkpoint" / "state.json").find("\"world_size\": 2"),
      std::string::npos);
  const double d = LossDifference(dir / "nproc", dir / "torchrun", 3);
  std::cout << "torchrun against --nproc 2: losses within " << d << "\n";
  EXPECT_LE(d, 1e-5);
}

// Rank 0 and rank 1 in two network namespaces joined by a veth pair (two_machines.sh), started
// with docs/training.md's two-machine commands: the losses of --nproc 2.
TEST(DataParallel, TwoMachinesGiveTheLossesOfNproc) {
  const ap::test::TempDir tmp("ap_ddp_machines");
  const fs::path dir = tmp.path();
  const std::string cfg = WriteConfig(dir, 3, 32).string();
  const ap::test::CommandResult r = ap::test::RunCommand(
      "bash '" + std::string(AP_SOURCE_DIR) + "/tests/train/two_machines.sh' '" + kTool + "' '" +
      cfg + "' '" + (dir / "machines").string() + "' '" + dir.string() + "' 2>&1");
  if (r.exit_code == 77) GTEST_SKIP() << r.output;
  ASSERT_EQ(r.exit_code, 0) << r.output << ap::test::Slurp(dir / "rank0.log")
                            << ap::test::Slurp(dir / "rank1.log");
  EXPECT_NE(ap::test::Slurp(dir / "rank0.log").find("world size 2"), std::string::npos)
      << ap::test::Slurp(dir / "rank0.log");
  TrainWithNproc(cfg, dir);
  const double d = LossDifference(dir / "nproc", dir / "machines", 3);
  std::cout << "two namespaces against --nproc 2: losses within " << d << "\n";
  EXPECT_LE(d, 1e-5);
}

}  // namespace
