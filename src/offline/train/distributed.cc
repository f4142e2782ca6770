// c10d process groups and the bucketed gradient all-reduce; see distributed.h.
#include "offline/train/distributed.h"

#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
// libtorch's own targets define USE_C10D_GLOO, and USE_C10D_NCCL where it was built with NCCL
// (a CUDA build): the NCCL backend is there exactly when the libtorch has it.
#ifdef USE_C10D_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>

#include "core/error.h"

namespace ap {

namespace {

using Clock = std::chrono::steady_clock;

// An integer environment variable in [lo, hi]; `fallback` when unset.
long EnvInt(const char* name, long fallback, long lo, long hi) {
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return fallback;
  char* end = nullptr;
  const long x = std::strtol(v, &end, 10);
  if (*end != '\0' || x < lo || x > hi)
    throw Error(std::string("environment: ") + name + "='" + v + "' is not an integer in [" +
                std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return x;
}

std::string SecondsText(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g s", s);
  return buf;
}

bool IsLoopback(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1";
}

}  // namespace

RankEnv RankEnvFromEnvironment() {
  RankEnv e;
  const bool has_rank = std::getenv("RANK") != nullptr, has_world = std::getenv("WORLD_SIZE");
  if (has_rank != has_world)
    throw Error("environment: RANK and WORLD_SIZE must be set together (as torchrun does)");
  e.world = static_cast<int>(EnvInt("WORLD_SIZE", 1, 1, 4096));
  e.rank = static_cast<int>(EnvInt("RANK", 0, 0, 4095));
  if (e.rank >= e.world)
    throw Error("environment: RANK " + std::to_string(e.rank) + " is not below WORLD_SIZE " +
                std::to_string(e.world));
  e.local_rank = static_cast<int>(EnvInt("LOCAL_RANK", e.rank, 0, 4095));
  if (const char* a = std::getenv("MASTER_ADDR"); a != nullptr && *a != '\0') e.master_addr = a;
  e.master_port = static_cast<int>(EnvInt("MASTER_PORT", 29500, 1, 65535));
  if (const char* a = std::getenv("TORCHELASTIC_USE_AGENT_STORE"); a && std::string(a) == "True") {
    e.agent_store = true;
    e.store_prefix =
        "/worker/attempt_" + std::to_string(EnvInt("TORCHELASTIC_RESTART_COUNT", 0, 0, 1 << 30));
  }
  return e;
}

struct DataParallel::Group {
  const char* backend = "gloo";
  c10::intrusive_ptr<c10d::Store> store;
  std::function<c10::intrusive_ptr<c10d::Work>(std::vector<at::Tensor>&,
                                               const c10d::AllreduceOptions&)>
      allreduce;
  std::function<c10::intrusive_ptr<c10d::Work>(std::vector<at::Tensor>&)> broadcast;
  std::vector<c10::intrusive_ptr<c10d::Work>> works;  // per bucket, this step
};

DataParallel::DataParallel(const RankEnv& env, torch::Device device, double timeout_s)
    : env_(env), device_(device), timeout_s_(timeout_s), group_(std::make_unique<Group>()) {
  const auto timeout = std::chrono::milliseconds(static_cast<long long>(timeout_s * 1000));
  const std::string where = "rank " + std::to_string(env.rank) + " of " +
                            std::to_string(env.world) + ", rendezvous at " + env.master_addr + ":" +
                            std::to_string(env.master_port);
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<std::uint16_t>(env.master_port);
    so.isServer = env.rank == 0 && !env.agent_store;
    so.numWorkers = static_cast<std::size_t>(env.world);
    so.waitWorkers = !env.agent_store;
    so.timeout = timeout;
    group_->store = c10::make_intrusive<c10d::TCPStore>(env.master_addr, so);
    if (env.agent_store)
      group_->store = c10::make_intrusive<c10d::PrefixStore>(env.store_prefix, group_->store);
    if (device.is_cuda()) {
#ifdef USE_C10D_NCCL
      auto opts = c10d::ProcessGroupNCCL::Options::create();
      opts->timeout = timeout;
      auto pg =
          c10::make_intrusive<c10d::ProcessGroupNCCL>(group_->store, env.rank, env.world, opts);
      group_->backend = "nccl";
      group_->allreduce = [pg](std::vector<at::Tensor>& t, const c10d::AllreduceOptions& o) {
        return pg->allreduce(t, o);
      };
      group_->broadcast = [pg](std::vector<at::Tensor>& t) { return pg->broadcast(t); };
#endif
    }
    if (!group_->allreduce) {  // the CPU, or CUDA tensors without NCCL (Gloo copies them)
      auto opts = c10d::ProcessGroupGloo::Options::create(timeout);
      if (const char* ifname = std::getenv("GLOO_SOCKET_IFNAME"); ifname && *ifname)
        opts->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
      else if (IsLoopback(env.master_addr))
        opts->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
      else
        opts->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
      opts->threads = 1;
      auto pg =
          c10::make_intrusive<c10d::ProcessGroupGloo>(group_->store, env.rank, env.world, opts);
      group_->allreduce = [pg](std::vector<at::Tensor>& t, const c10d::AllreduceOptions& o) {
        return pg->allreduce(t, o);
      };
      group_->broadcast = [pg](std::vector<at::Tensor>& t) { return pg->broadcast(t); };
    }
  } catch (const std::exception& e) {
    throw Error(
        where + ": cannot join the process group within " + SecondsText(timeout_s) +
        " (are all WORLD_SIZE ranks started, and MASTER_ADDR:MASTER_PORT reachable?): " + e.what());
  }
}

DataParallel::~DataParallel() = default;

const char* DataParallel::backend() const { return group_->backend; }

void DataParallel::Fail(const std::string& during, const std::exception& e) const {
  std::string what = e.what();
  if (const auto nl = what.find('\n'); nl != std::string::npos) what.resize(nl);
  throw Error("rank " + std::to_string(env_.rank) + " of " + std::to_string(env_.world) + ": " +
              during + " failed (a rank died, hung for over " + SecondsText(timeout_s_) +
              " or stopped): " + what);
}

void DataParallel::Broadcast(const std::vector<torch::Tensor>& tensors) {
  torch::NoGradGuard no_grad;
  try {
    for (const torch::Tensor& t : tensors) {
      std::vector<at::Tensor> one{t.detach()};
      group_->broadcast(one)->wait();
    }
  } catch (const std::exception& e) {
    Fail("the broadcast of rank 0's weights", e);
  }
}

void DataParallel::Mean(torch::Tensor* t) {
  std::vector<at::Tensor> one{t->to(device_)};  // NCCL reduces device tensors only
  try {
    group_->allreduce(one, c10d::AllreduceOptions())->wait();
  } catch (const std::exception& e) {
    Fail("averaging the losses", e);
  }
  *t = one[0].to(t->device()).div_(env_.world);
}

void DataParallel::CheckSame(long long value, const std::string& what) {
  // The maximum of (value, -value) over the ranks: (max, -min).
  std::vector<at::Tensor> one{
      torch::tensor({static_cast<double>(value), -static_cast<double>(value)}, torch::kDouble)
          .to(device_)};
  try {
    c10d::AllreduceOptions o;
    o.reduceOp = c10d::ReduceOp::MAX;
    group_->allreduce(one, o)->wait();
  } catch (const std::exception& e) {
    Fail("comparing " + what, e);
  }
  const torch::Tensor v = one[0].to(torch::kCPU);
  const auto hi = static_cast<long long>(v[0].item<double>()),
             lo = static_cast<long long>(-v[1].item<double>());
  if (hi != lo)
    throw Error("rank " + std::to_string(env_.rank) + " of " + std::to_string(env_.world) + ": " +
                what + " differs between the ranks (" + std::to_string(lo) + " to " +
                std::to_string(hi) + ", here " + std::to_string(value) +
                "): every rank must read the same config and the same run.out_dir (a shared "
                "folder)");
}

void DataParallel::Attach(const std::vector<torch::Tensor>& params, std::size_t bucket_bytes) {
  params_ = params;
  slot_.assign(params.size(), {0, 0});
  buckets_.clear();
  std::size_t bytes = 0;
  for (std::size_t k = params.size(); k-- > 0;) {
    if (buckets_.empty() || bytes >= bucket_bytes) {
      buckets_.emplace_back();
      bytes = 0;
    }
    Bucket& b = buckets_.back();
    slot_[k] = {buckets_.size() - 1, b.params.size()};
    b.offsets.push_back(b.params.empty() ? 0 : b.offsets.back() + params[b.params.back()].numel());
    b.params.push_back(k);
    bytes += static_cast<std::size_t>(params[k].numel()) * params[k].element_size();
  }
  for (Bucket& b : buckets_) {
    const std::int64_t n = b.offsets.back() + params[b.params.back()].numel();
    b.flat = torch::zeros({n}, params[b.params.front()].options().requires_grad(false));
    b.filled.assign(b.params.size(), false);
    b.pending = b.params.size();
  }
  group_->works.assign(buckets_.size(), {});
  for (std::size_t k = 0; k < params.size(); ++k) {
    params_[k].register_hook([this, k](torch::Tensor grad) {
      const auto [bi, i] = slot_[k];
      Bucket& b = buckets_[bi];
      b.flat.narrow(0, b.offsets[i], grad.numel()).copy_(grad.reshape({-1}));
      b.filled[i] = true;
      if (--b.pending == 0) Launch(b);
    });
  }
}

void DataParallel::Launch(Bucket& b) {
  b.launched = true;
  try {
    std::vector<at::Tensor> one{b.flat};
    group_->works[static_cast<std::size_t>(&b - buckets_.data())] =
        group_->allreduce(one, c10d::AllreduceOptions());
  } catch (const std::exception& e) {
    Fail("starting the gradient all-reduce", e);
  }
}

void DataParallel::FinishGradients() {
  torch::NoGradGuard no_grad;
  // Buckets with a parameter that got no gradient this step: zeros for it, then all-reduce.
  for (Bucket& b : buckets_) {
    if (b.launched) continue;
    for (std::size_t i = 0; i < b.params.size(); ++i)
      if (!b.filled[i]) b.flat.narrow(0, b.offsets[i], params_[b.params[i]].numel()).zero_();
    Launch(b);
  }
  const auto t0 = Clock::now();
  try {
    for (auto& w : group_->works) w->wait();
  } catch (const std::exception& e) {
    Fail("the gradient all-reduce", e);
  }
  wait_s_ += std::chrono::duration<double>(Clock::now() - t0).count();
  const double inv = 1.0 / env_.world;
  for (Bucket& b : buckets_) {
    b.flat.mul_(inv);
    for (std::size_t i = 0; i < b.params.size(); ++i) {
      torch::Tensor& p = params_[b.params[i]];
      torch::Tensor mean = b.flat.narrow(0, b.offsets[i], p.numel()).view(p.sizes());
      if (p.grad().defined())
        p.mutable_grad().copy_(mean);
      else
        p.mutable_grad() = mean.clone();
    }
    b.filled.assign(b.params.size(), false);
    b.pending = b.params.size();
    b.launched = false;
  }
}

}  // namespace ap
