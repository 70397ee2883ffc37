#include "tandem/policy/distributed.hpp"

#include <fmt/format.h>

#include <charconv>
#include <cstdlib>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

// The value of the first of `names` that is set, or nullptr; `used` names it for messages.
const char* first_set(const std::function<const char*(const char*)>& lookup,
                      std::initializer_list<const char*> names, std::string& used) {
  for (const char* name : names) {
    if (const char* value = lookup(name); value != nullptr && *value != '\0') {
      used = name;
      return value;
    }
  }
  return nullptr;
}

int parse_int(const char* value, const std::string& name, int low, int high) {
  int parsed = 0;
  const char* end = value + std::char_traits<char>::length(value);
  const auto [ptr, ec] = std::from_chars(value, end, parsed);
  if (ec != std::errc{} || ptr != end || parsed < low || parsed > high) {
    throw ConfigError(fmt::format("environment variable {}=\"{}\" must be an integer in {}..{}",
                                  name, value, low, high));
  }
  return parsed;
}

// What went wrong in a c10d or Gloo call, in one line (c10::Error carries a C++ backtrace).
std::string first_line(const std::exception& e) {
  const auto* c10 = dynamic_cast<const c10::Error*>(&e);
  const std::string text = c10 != nullptr ? c10->what_without_backtrace() : e.what();
  return text.substr(0, text.find('\n'));
}

bool is_loopback(const std::string& address) {
  return address == "localhost" || address.rfind("127.", 0) == 0 || address == "::1";
}

}  // namespace

DistributedConfig distributed_from_environment(
    const std::function<const char*(const char*)>& lookup_or_empty) {
  const std::function<const char*(const char*)> lookup =
      lookup_or_empty ? lookup_or_empty : [](const char* name) { return std::getenv(name); };
  DistributedConfig config;
  std::string size_name, rank_name, local_name, name;
  const char* size = first_set(lookup, {"WORLD_SIZE", "SLURM_NTASKS"}, size_name);
  const char* rank = first_set(lookup, {"RANK", "SLURM_PROCID"}, rank_name);
  if (size == nullptr && rank == nullptr) return config;
  if (size == nullptr || rank == nullptr) {
    throw ConfigError(fmt::format(
        "environment: {} is set but {} is not; a data-parallel run needs both RANK and "
        "WORLD_SIZE (or Slurm's SLURM_PROCID and SLURM_NTASKS)",
        size != nullptr ? size_name : rank_name, size != nullptr ? "RANK" : "WORLD_SIZE"));
  }
  config.world_size = parse_int(size, size_name, 1, 1 << 16);
  config.rank = parse_int(rank, rank_name, 0, config.world_size - 1);
  if (const char* local = first_set(lookup, {"LOCAL_RANK", "SLURM_LOCALID"}, local_name)) {
    config.local_rank = parse_int(local, local_name, 0, config.world_size - 1);
  } else {
    config.local_rank = config.rank;
  }
  if (const char* addr = first_set(lookup, {"MASTER_ADDR"}, name)) config.master_addr = addr;
  if (const char* port = first_set(lookup, {"MASTER_PORT"}, name)) {
    config.master_port = parse_int(port, name, 1, 65535);
  }
  return config;
}

struct ProcessGroup::Backend {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
};

ProcessGroup::ProcessGroup(const DistributedConfig& config)
    : config_(config), backend_(std::make_unique<Backend>()) {
  if (config.world_size < 1 || config.rank < 0 || config.rank >= config.world_size) {
    throw ConfigError(
        fmt::format("process group: rank {} is not in 0..{}", config.rank, config.world_size - 1));
  }
  const std::string where = fmt::format("{}:{}", config.master_addr, config.master_port);
  c10d::TCPStoreOptions options;
  options.port = static_cast<std::uint16_t>(config.master_port);
  options.isServer = config.rank == 0;
  options.numWorkers = static_cast<std::size_t>(config.world_size);
  options.waitWorkers = true;
  options.timeout = config.rendezvous_timeout;
  try {
    backend_->store = c10::make_intrusive<c10d::TCPStore>(config.master_addr, options);
    // Gloo connects its mesh within the options' timeout; each all-reduce sets its own
    auto gloo = c10d::ProcessGroupGloo::Options::create(config.rendezvous_timeout);
    // a loopback rendezvous is one machine: bind Gloo there too, whatever the hostname resolves to
    gloo->devices.push_back(
        is_loopback(config.master_addr)
            ? c10d::ProcessGroupGloo::createDeviceForHostname(config.master_addr)
            : c10d::ProcessGroupGloo::createDefaultDevice());
    gloo->threads = 1;
    backend_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(backend_->store, config.rank,
                                                                  config.world_size, gloo);
  } catch (const std::exception& e) {
    const std::string hint =
        config.rank == 0
            ? fmt::format(
                  "check that all {} ranks start with MASTER_ADDR and MASTER_PORT naming "
                  "this machine and port",
                  config.world_size)
            : std::string(
                  "check that rank 0 runs and every rank has the same MASTER_ADDR, "
                  "MASTER_PORT and WORLD_SIZE");
    throw Error(fmt::format(
        "rank {} of {}: the rendezvous at {} (MASTER_ADDR:MASTER_PORT) did not complete "
        "(time-out {:g} s per stage: {}); {}",
        config.rank, config.world_size, where,
        std::chrono::duration<double>(config.rendezvous_timeout).count(), first_line(e), hint));
  }
}

ProcessGroup::~ProcessGroup() = default;

void ProcessGroup::average(const std::vector<torch::Tensor>& tensors) {
  if (tensors.empty() || config_.world_size == 1) return;
  std::vector<torch::Tensor> flat;
  flat.reserve(tensors.size());
  for (const torch::Tensor& t : tensors)
    flat.push_back(t.detach().reshape({-1}).to(torch::kFloat32));
  std::vector<torch::Tensor> buffer{torch::cat(flat)};
  try {
    c10d::AllreduceOptions options;
    options.timeout = config_.collective_timeout;
    backend_->group->allreduce(buffer, options)->wait();
  } catch (const std::exception& e) {
    throw Error(fmt::format("rank {} of {}: all-reduce failed (a rank stopped?): {}", config_.rank,
                            config_.world_size, first_line(e)));
  }
  buffer[0].div_(config_.world_size);
  torch::NoGradGuard guard;
  std::int64_t offset = 0;
  for (const torch::Tensor& t : tensors) {
    const std::int64_t n = t.numel();
    t.copy_(buffer[0].narrow(0, offset, n).view(t.sizes()));
    offset += n;
  }
}

}  // namespace tandem
