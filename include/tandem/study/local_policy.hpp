#pragma once
// A trained tandem policy, optionally steered and pulled toward the basins, as a ChunkPolicy.

#include <optional>

#include "tandem/policy/policy.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/study/rollout.hpp"

namespace tandem {

/// The chunk a sampler bound to the current observation yields: the base policy's sample, or
/// the steered (and pulled) one when `steering` is given, with the chosen particle's reward.
[[nodiscard]] ChunkDecision sample_decision(Sampler& sampler, const FkSteering* steering,
                                            const RobotState& current, Rng& rng);

/// Runs a Policy in-process: builds its observation from the history (frames 1 / policy rate
/// apart in simulated time, the oldest repeated at the start), then samples the base policy or
/// the FK-steered one.
class LocalPolicy final : public ChunkPolicy {
 public:
  /// Without `steering` the base policy is sampled (one particle).
  LocalPolicy(Policy policy, std::optional<FkSteering> steering);

  [[nodiscard]] ActionMask mask() const override { return policy_.mask(); }
  [[nodiscard]] int horizon() const override { return policy_.config().window.t_pred; }
  [[nodiscard]] std::vector<std::string> cameras() const override;
  [[nodiscard]] ChunkDecision decide(const std::deque<ObservationFrame>& history,
                                     Rng& rng) override;
  /// The policy observation for `history`; throws DataError naming a missing key.
  [[nodiscard]] PolicyObservation observation(const std::deque<ObservationFrame>& history) const;

 private:
  Policy policy_;
  std::optional<FkSteering> steering_;
};

}  // namespace tandem
