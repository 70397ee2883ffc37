#include "policy_source.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/runtime/remote_policy.hpp"
#include "tandem/runtime/transition.hpp"

namespace tandem::cli {

void add_policy_source_options(CLI::App& command, PolicySource& source) {
  command.add_option("--policy", source.policy, "run directory or checkpoint");
  command.add_option("--remote", source.remote,
                     "an openpi-protocol server (tandem serve) instead: ws://host:port (API key: "
                     "$TANDEM_API_KEY)");
  add_steering_options(command, source.steering);
  command
      .add_option("--transition", source.transition,
                  "how chunks are joined: align (the paper's), plain, ensemble, aggregate[-latest, "
                  "-average, -conservative], rtc, bid or roll-forward (docs/transitions.md)")
      ->capture_default_str();
  command.add_option("--weak-policy", source.weak_policy,
                     "--transition bid: a weaker policy for the forward contrast (an early "
                     "checkpoint)");
  command.add_option("--threads", source.threads, "torch intra-op threads")->capture_default_str();
}

std::unique_ptr<ChunkPolicy> make_policy(const PolicySource& o, double& policy_rate_hz) {
  if (o.policy.empty() == o.remote.empty())
    throw ConfigError("give either --policy runs/NAME or --remote ws://host:port");
  const TransitionStrategy strategy = transition_strategy(o.transition);
  if (!o.remote.empty()) {
    if (strategy.guidance.kind == ChunkGuidance::Kind::kBid ||
        strategy.transition == Transition::kRollForward) {
      throw ConfigError(fmt::format(
          "--transition {} samples against the executor's plan: it needs --policy (a served "
          "policy takes the plan for rtc only)",
          o.transition));
    }
    if (o.steering.any()) {
      throw ConfigError(
          "with --remote the server samples and steers: start `tandem serve` with --steer/--pull");
    }
    auto remote = std::make_unique<RemotePolicy>(o.remote, 10.0, api_key_from_environment());
    if (strategy.guidance.kind == ChunkGuidance::Kind::kRtc) remote->enable_rtc();
    policy_rate_hz = remote->policy_rate_hz();
    return remote;
  }
  set_compute_threads(o.threads);
  Policy policy = Policy::load(o.policy);
  policy_rate_hz = policy.config().window.policy_rate_hz;
  std::optional<Policy> weak;
  if (!o.weak_policy.empty()) weak = Policy::load(o.weak_policy);
  return std::make_unique<LocalPolicy>(std::move(policy), make_steering(o.steering),
                                       strategy.guidance, std::move(weak));
}

}  // namespace tandem::cli
