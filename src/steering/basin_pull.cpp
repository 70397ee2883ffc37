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
  ActionChunk absolute = to_absolute(chunk, mask, reference);
  for (Eigen::Index h = 0; h < absolute.rows(); ++h) {
    absolute.row(h).head<3>() =
        (1.0 - weight) * absolute.row(h).head<3>() + weight * basin.transpose();
  }
  return to_relative(absolute, mask, reference);
}

}  // namespace tandem
