// Data-parallel training over libtorch's c10d (docs/training.md "Several processes"): where a
// process sits in a run (torchrun's environment), the process group (Gloo on the CPU; NCCL on
// CUDA devices where libtorch was built with it, else Gloo) and the gradient all-reduce, bucketed
// and started from autograd hooks while the backward pass is still running. Internal to the
// trainer: this header includes <torch/torch.h>.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace ap {

// torchrun's variables: RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT. Unset RANK and
// WORLD_SIZE mean one process of one.
struct RankEnv {
  int rank = 0, world = 1, local_rank = 0;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  // torchrun's static rendezvous (its default, TORCHELASTIC_USE_AGENT_STORE=True): its agent
  // already serves the store at MASTER_ADDR:MASTER_PORT, so every rank is a client, its keys
  // under "/worker/attempt_<TORCHELASTIC_RESTART_COUNT>/" as PyTorch's ranks put them.
  bool agent_store = false;
  std::string store_prefix;
};
// Throws ap::Error naming the variable when one is malformed or they disagree.
RankEnv RankEnvFromEnvironment();

class DataParallel {
 public:
  // Joins the run's process group (rank 0, or torchrun's agent, serves the rendezvous store at
  // MASTER_ADDR:MASTER_PORT); NCCL when `device` is CUDA, else Gloo. Every collective fails with an
  // ap::Error after `timeout_s` instead of waiting for a rank that died or hangs.
  DataParallel(const RankEnv& env, torch::Device device, double timeout_s);
  ~DataParallel();
  DataParallel(const DataParallel&) = delete;
  DataParallel& operator=(const DataParallel&) = delete;

  int rank() const { return env_.rank; }
  int world() const { return env_.world; }
  const char* backend() const;

  // Every rank's tensors become rank 0's (in place).
  void Broadcast(const std::vector<torch::Tensor>& tensors);
  // `t` (a CPU tensor) becomes the mean of every rank's `t`.
  void Mean(torch::Tensor* t);
  // Every rank's value must be the same; else throws ap::Error with `what` and each extreme.
  void CheckSame(long long value, const std::string& what);

  // Gradient averaging for `params`: hooks copy each gradient into its bucket as the backward
  // pass makes it, and a bucket's all-reduce starts as soon as it is full (buckets of about
  // `bucket_bytes`, in reverse order of the parameters, as gradients arrive).
  void Attach(const std::vector<torch::Tensor>& params, std::size_t bucket_bytes);
  // After backward(): waits for every bucket (a parameter without a gradient counts as zero)
  // and leaves the mean over the ranks in each parameter's grad().
  void FinishGradients();
  // Seconds spent waiting for the all-reduce in FinishGradients, in total.
  double wait_seconds() const { return wait_s_; }

 private:
  struct Group;
  struct Bucket {
    std::vector<std::size_t> params;    // indices into params_
    std::vector<std::int64_t> offsets;  // of each parameter in `flat`
    torch::Tensor flat;
    std::vector<bool> filled;
    std::size_t pending = 0;
    bool launched = false;
  };
  void Launch(Bucket& b);
  [[noreturn]] void Fail(const std::string& during, const std::exception& e) const;

  RankEnv env_;
  torch::Device device_;
  double timeout_s_;
  std::unique_ptr<Group> group_;
  std::vector<torch::Tensor> params_;
  std::vector<std::pair<std::size_t, std::size_t>> slot_;  // parameter -> (bucket, index)
  std::vector<Bucket> buckets_;
  double wait_s_ = 0;
};

}  // namespace ap
