#pragma once
// Basin pull: interpolating the chosen chunk toward the active basin (paper Sec. 5, SPEC §5).

#include <span>

#include "tandem/core/action.hpp"
#include "tandem/steering/reward.hpp"

namespace tandem {

/// w_pull = r_curr (max_l r_traj^(l) r_drift^(l))^p over the particles' reward terms; 0 when
/// r_curr is 0 or there are no particles.
[[nodiscard]] double pull_weight(std::span<const RewardTerms> particles, double p);

/// pos(a~_h) = (1 - w) pos(a_h) + w B_j for every h, other dimensions unchanged. The chunk is in
/// the mask's action space relative to `reference` and so is the result.
[[nodiscard]] ActionChunk apply_pull(const ActionChunk& chunk, const ActionMask& mask,
                                     const RobotState& reference, const Eigen::Vector3d& basin,
                                     double weight);

}  // namespace tandem
