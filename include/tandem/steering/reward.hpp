#pragma once
// The basin-anchored steering reward (paper Sec. 5, SPEC §5).

#include <Eigen/Core>

#include "tandem/steering/basins.hpp"

namespace tandem {

/// Reward hyper-parameters (paper Table 4).
struct RewardConfig {
  double k = 100.0;  ///< sharpness of phi (1/m)
  double s = 2.0;    ///< drift penalty scale (1/m)

  /// Throws ConfigError naming the field unless both are positive and finite.
  void validate() const;
};

/// The three factors of r = r_curr * r_traj * r_drift for one chunk.
struct RewardTerms {
  double curr = 0.0;   ///< phi(x_curr)
  double traj = 0.0;   ///< phi(pos(a_end))
  double drift = 0.0;  ///< exp(-s max(0, d(pos(a_end)) - d(x_curr)))
  /// r = curr * traj * drift.
  [[nodiscard]] double total() const { return curr * traj * drift; }
};

/// Evaluates the reward of chunks against the active basin of the current end-effector position.
class BasinReward {
 public:
  /// Throws ConfigError when the basin set is empty or the config is invalid.
  BasinReward(Basins basins, const RewardConfig& config);

  /// m_j: phi's midpoint, R_j - 4/k floored at R_j / 2, so phi(R_j) <= sigmoid(-4) ~ 0.018 and
  /// phi(0) = sigmoid(k m_j) is near 1 whenever k R_j is large.
  [[nodiscard]] double midpoint(int j) const;
  /// phi(x) = sigmoid(-k (d(x) - m_j)) when d(x) = ||x - B_j|| <= R_j, else 0.
  [[nodiscard]] double phi(const Eigen::Vector3d& x, int j) const;
  /// The reward terms of a chunk ending at `end_position` when the robot is at `current` and the
  /// active basin is j. A non-finite end position scores 0.
  [[nodiscard]] RewardTerms evaluate(const Eigen::Vector3d& end_position,
                                     const Eigen::Vector3d& current, int j) const;

  /// The basins the reward is anchored on.
  [[nodiscard]] const Basins& basins() const { return basins_; }
  /// The hyper-parameters in force.
  [[nodiscard]] const RewardConfig& config() const { return config_; }

 private:
  Basins basins_;
  RewardConfig config_;
};

}  // namespace tandem
