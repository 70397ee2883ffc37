#pragma once
// Selecting the frames of a demonstration where the robot waits (SPEC §4).

#include <Eigen/Core>
#include <vector>

namespace tandem {

/// When a stretch of a trajectory counts as waiting.
struct WaitingConfig {
  double max_speed = 0.01;    ///< v_wait: end-effector speed below this (m/s) is "still"
  double min_duration = 1.0;  ///< t_wait: the robot must stay still this long (s)

  /// Throws ConfigError naming the field when a value is not positive.
  void validate() const;
};

/// Indices of the frames that lie in a waiting stretch: a maximal run of consecutive segments
/// (frame i to i+1) whose speed ||x_{i+1} - x_i|| / (t_{i+1} - t_i) is below max_speed, lasting
/// at least min_duration from its first to its last frame. `positions` is N x 3, `timestamps`
/// strictly increasing; throws DataError naming the shape otherwise.
[[nodiscard]] std::vector<int> waiting_frames(const Eigen::VectorXd& timestamps,
                                              const Eigen::MatrixXd& positions,
                                              const WaitingConfig& config);

}  // namespace tandem
