#include "tandem/steering/basin_pull.hpp"

#include <algorithm>
#include <cmath>

namespace tandem {

double pull_weight(std::span<const RewardTerms> particles, double p) {
  if (particles.empty()) return 0.0;
  double best = 0.0;
  for (const RewardTerms& t : particles) {
    const double conservative = t.traj * t.drift;
    if (conservative > best) best = conservative;  // NaN never wins
  }
  const double w = particles.front().curr * std::pow(best, p);
  return std::isfinite(w) ? std::clamp(w, 0.0, 1.0) : 0.0;
}

ActionChunk apply_pull(const ActionChunk& chunk, const ActionMask& mask,
                       const RobotState& reference, const Eigen::Vector3d& basin, double weight) {
  if (weight == 0.0) return chunk;
  ActionChunk out = chunk;
  for (Eigen::Index h = 0; h < out.rows(); ++h) {
    const Eigen::Vector3d p = absolute_position(chunk, static_cast<int>(h), mask, reference);
    const Eigen::Vector3d pulled = (1.0 - weight) * p + weight * basin;
    for (int i = 0; i < 3; ++i) {
      out(h, i) = mask.is_delta(i) ? pulled[i] - reference.pose.position[i] : pulled[i];
    }
  }
  return out;
}

}  // namespace tandem
