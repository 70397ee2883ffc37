#pragma once
// A trained tandem policy, optionally steered and pulled toward the basins, as a ChunkPolicy.

#include <optional>

#include "tandem/policy/policy.hpp"
#include "tandem/runtime/chunk_policy.hpp"
#include "tandem/steering/fk_steering.hpp"

namespace tandem {

/// The chunk a sampler bound to the current observation yields: the base policy's sample, or
/// the steered (and pulled) one when `steering` is given, with the chosen particle's reward.
[[nodiscard]] ChunkDecision sample_decision(Sampler& sampler, const FkSteering* steering,
                                            const RobotState& current, Rng& rng);

/// The policy observation for `history` under `window` (H frames 1 / policy rate apart in
/// simulated time, the oldest repeated at the start); throws DataError naming a missing key.
[[nodiscard]] PolicyObservation policy_observation(const std::deque<ObservationFrame>& history,
                                                   const WindowSpec& window);

/// The cameras of image keys named <camera>_image with their image sizes (the same order);
/// throws ConfigError for other names.
[[nodiscard]] std::vector<Camera> policy_cameras(const std::vector<std::string>& image_keys,
                                                 const std::vector<ImageSize>& sizes);

/// Runs a Policy in-process: builds its observation from the history (frames 1 / policy rate
/// apart in simulated time, the oldest repeated at the start), then samples the base policy or
/// the FK-steered one.
class LocalPolicy final : public ChunkPolicy {
 public:
  /// Without `steering` the base policy is sampled (one particle).
  LocalPolicy(Policy policy, std::optional<FkSteering> steering);

  [[nodiscard]] ActionMask mask() const override { return policy_.mask(); }
  [[nodiscard]] int horizon() const override { return policy_.config().window.t_pred; }
  [[nodiscard]] std::vector<Camera> cameras() const override;
  [[nodiscard]] ChunkDecision decide(const std::deque<ObservationFrame>& history,
                                     Rng& rng) override;

 private:
  Policy policy_;
  std::optional<FkSteering> steering_;
};

}  // namespace tandem
