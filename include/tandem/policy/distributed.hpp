#pragma once
// Data-parallel training over torch.distributed's c10d with the Gloo backend (docs/policies.md
// "Data-parallel training"): where a rank sits in a run, the rendezvous and the all-reduce.

#include <torch/torch.h>

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace tandem {

/// One rank's place in a data-parallel run, as torchrun and Slurm describe it.
struct DistributedConfig {
  int rank = 0;
  int world_size = 1;
  int local_rank = 0;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  /// How long the rendezvous waits for every rank before giving up.
  std::chrono::milliseconds rendezvous_timeout{std::chrono::seconds(120)};
  /// How long an all-reduce waits for a slow rank (rank 0 validates and writes meanwhile).
  std::chrono::milliseconds collective_timeout{std::chrono::minutes(30)};
};

/// Reads RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR and MASTER_PORT (torchrun), falling back to
/// Slurm's SLURM_PROCID, SLURM_NTASKS and SLURM_LOCALID; a single rank when neither is set.
/// `lookup` reads a variable (std::getenv by default). Throws ConfigError naming the variable
/// when a value is not an integer in range or the set is incomplete.
[[nodiscard]] DistributedConfig distributed_from_environment(
    const std::function<const char*(const char*)>& lookup = {});

/// The ranks of one run joined over Gloo. Rank 0 hosts the rendezvous (a c10d TCPStore).
class ProcessGroup {
 public:
  /// Joins the rendezvous at master_addr:master_port; throws Error naming the address and the
  /// ranks' variables when the other ranks do not arrive within rendezvous_timeout.
  explicit ProcessGroup(const DistributedConfig& config);
  ~ProcessGroup();
  ProcessGroup(const ProcessGroup&) = delete;
  ProcessGroup& operator=(const ProcessGroup&) = delete;

  [[nodiscard]] int rank() const { return config_.rank; }
  [[nodiscard]] int world_size() const { return config_.world_size; }
  /// Replaces each float tensor by its mean over the ranks (packed into one all-reduce). Every
  /// rank must pass tensors of the same shapes in the same order; throws Error when a peer is gone.
  void average(const std::vector<torch::Tensor>& tensors);

 private:
  struct Backend;
  DistributedConfig config_;
  std::unique_ptr<Backend> backend_;
};

}  // namespace tandem
