#pragma once
// --policy or --remote (with the steering flags and --threads), shared by tandem rollout and run.

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "steering_options.hpp"
#include "tandem/runtime/chunk_policy.hpp"

namespace tandem::cli {

/// Where the chunks come from.
struct PolicySource {
  std::string policy;  ///< a run directory or checkpoint, run in-process
  std::string remote;  ///< or an openpi-protocol server, ws://host:port
  SteeringOptions steering;
  int threads = 1;                   ///< torch intra-op threads for an in-process policy
  std::string transition = "align";  ///< chunk-transition strategy (docs/transitions.md)
  std::string weak_policy;           ///< BID's weaker policy
};

/// Adds --policy, --remote, the steering flags, --transition, --weak-policy and --threads to
/// `command`.
void add_policy_source_options(CLI::App& command, PolicySource& source);

/// The policy the options name; `policy_rate_hz` receives its rate. Throws ConfigError unless
/// exactly one of --policy and --remote is given, or when --remote is combined with steering or
/// a strategy that samples against the executor's plan.
[[nodiscard]] std::unique_ptr<ChunkPolicy> make_policy(const PolicySource& source,
                                                       double& policy_rate_hz);

}  // namespace tandem::cli
