#pragma once
// Target tracking with velocity and acceleration limits, like an arm's Cartesian controller.

#include <Eigen/Core>

namespace tandem::sim {

/// Limits of the simulated arm's Cartesian controller.
struct CartesianLimits {
  double max_speed = 0.6;  ///< m/s
  double max_accel = 3.0;  ///< m/s^2
};

/// Moves a point toward a target: accelerates at most max_accel, never faster than max_speed,
/// and brakes so that it stops at the target instead of overshooting.
class CartesianTracker {
 public:
  explicit CartesianTracker(const CartesianLimits& limits = {}) : limits_(limits) {}

  /// Places the point at `position`, at rest.
  void reset(const Eigen::Vector3d& position);
  /// Advances `dt` seconds toward `target`; returns the new position.
  const Eigen::Vector3d& update(const Eigen::Vector3d& target, double dt);

  /// Current position.
  [[nodiscard]] const Eigen::Vector3d& position() const { return position_; }
  /// Current velocity.
  [[nodiscard]] const Eigen::Vector3d& velocity() const { return velocity_; }

 private:
  CartesianLimits limits_;
  Eigen::Vector3d position_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity_ = Eigen::Vector3d::Zero();
};

}  // namespace tandem::sim
