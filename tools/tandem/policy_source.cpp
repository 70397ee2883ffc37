#include "policy_source.hpp"

#include "tandem/core/error.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/runtime/remote_policy.hpp"

namespace tandem::cli {

void add_policy_source_options(CLI::App& command, PolicySource& source) {
  command.add_option("--policy", source.policy, "run directory or checkpoint");
  command.add_option("--remote", source.remote,
                     "an openpi-protocol server (tandem serve) instead: ws://host:port (API key: "
                     "$TANDEM_API_KEY)");
  add_steering_options(command, source.steering);
  command.add_option("--threads", source.threads, "torch intra-op threads")->capture_default_str();
}

std::unique_ptr<ChunkPolicy> make_policy(const PolicySource& o, double& policy_rate_hz) {
  if (o.policy.empty() == o.remote.empty())
    throw ConfigError("give either --policy runs/NAME or --remote ws://host:port");
  if (!o.remote.empty()) {
    if (o.steering.any()) {
      throw ConfigError(
          "with --remote the server samples and steers: start `tandem serve` with --steer/--pull");
    }
    auto remote = std::make_unique<RemotePolicy>(o.remote, 10.0, api_key_from_environment());
    policy_rate_hz = remote->policy_rate_hz();
    return remote;
  }
  set_compute_threads(o.threads);
  Policy policy = Policy::load(o.policy);
  policy_rate_hz = policy.config().window.policy_rate_hz;
  return std::make_unique<LocalPolicy>(std::move(policy), make_steering(o.steering));
}

}  // namespace tandem::cli
