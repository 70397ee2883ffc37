#pragma once
// A trained tandem policy, optionally steered and pulled toward the basins, as a ChunkPolicy.

#include <optional>

#include "tandem/policy/policy.hpp"
#include "tandem/runtime/chunk_policy.hpp"
#include "tandem/steering/bid.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/steering/rtc.hpp"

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

/// How a LocalPolicy samples against the plan in force (ChunkContext; docs/transitions.md).
struct ChunkGuidance {
  enum class Kind {
    kNone,  ///< ignore the plan
    kRtc,   ///< Real-Time Chunking: inpaint the plan's rows (guided sampling, FK steering over it)
    kBid,   ///< Bidirectional Decoding over N samples (and N of a weaker policy when given)
  };
  Kind kind = Kind::kNone;
  RtcConfig rtc;
  BidConfig bid;
};

/// The history with its newest frame's robot state (and eef_pos, eef_quat, gripper features)
/// replaced by `state`: what state roll-forward conditions on.
[[nodiscard]] std::deque<ObservationFrame> rolled_forward(
    const std::deque<ObservationFrame>& history, const RobotState& state);

/// Runs a Policy in-process: builds its observation from the history (frames 1 / policy rate
/// apart in simulated time, the oldest repeated at the start; rolled forward to
/// ChunkContext::execution_state when one is given), then samples the base policy or the
/// FK-steered one, guided by RTC or chosen by BID when `guidance` says so.
class LocalPolicy final : public ChunkPolicy {
 public:
  /// Without `steering` the base policy is sampled (one particle). `weak`: BID's weaker policy
  /// (an early checkpoint of the same run). BID with `steering`: the basin reward is BID's third
  /// criterion (when steering.steer) and the chosen sample is pulled (when steering.pull).
  /// Throws ConfigError for a weak policy whose chunks differ in shape or mask.
  LocalPolicy(Policy policy, std::optional<FkSteering> steering, ChunkGuidance guidance = {},
              std::optional<Policy> weak = std::nullopt);

  [[nodiscard]] ActionMask mask() const override { return policy_.mask(); }
  [[nodiscard]] int horizon() const override { return policy_.config().window.t_pred; }
  [[nodiscard]] std::vector<Camera> cameras() const override;
  [[nodiscard]] ChunkDecision decide(const std::deque<ObservationFrame>& history,
                                     const ChunkContext&, Rng& rng) override;

 private:
  Policy policy_;
  std::optional<FkSteering> steering_;
  ChunkGuidance guidance_;
  std::optional<Policy> weak_;
};

}  // namespace tandem
