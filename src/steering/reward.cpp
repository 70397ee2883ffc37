#include "tandem/steering/reward.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem {

void RewardConfig::validate() const {
  if (!std::isfinite(k) || k <= 0.0) {
    throw ConfigError(fmt::format("steering.k must be positive (1/m), got {}", k));
  }
  if (!std::isfinite(s) || s <= 0.0) {
    throw ConfigError(fmt::format("steering.s must be positive (1/m), got {}", s));
  }
}

BasinReward::BasinReward(Basins basins, const RewardConfig& config)
    : basins_(std::move(basins)), config_(config) {
  config_.validate();
  if (basins_.size() == 0) throw ConfigError("steering: the basin set is empty");
}

double BasinReward::midpoint(int j) const {
  const double radius = basins_.at(j).radius;
  return std::max(radius - 4.0 / config_.k, radius / 2.0);
}

double BasinReward::phi(const Eigen::Vector3d& x, int j) const {
  const Basin& basin = basins_.at(j);
  const double d = (x - basin.center).norm();
  if (!(d <= basin.radius)) return 0.0;  // also 0 for a non-finite x
  return 1.0 / (1.0 + std::exp(config_.k * (d - midpoint(j))));
}

RewardTerms BasinReward::evaluate(const Eigen::Vector3d& end_position,
                                  const Eigen::Vector3d& current, int j) const {
  RewardTerms terms;
  terms.curr = phi(current, j);
  if (!end_position.allFinite()) return {terms.curr, 0.0, 0.0};
  terms.traj = phi(end_position, j);
  const Eigen::Vector3d& center = basins_.at(j).center;
  const double growth = (end_position - center).norm() - (current - center).norm();
  terms.drift = std::exp(-config_.s * std::max(0.0, growth));
  return terms;
}

}  // namespace tandem
