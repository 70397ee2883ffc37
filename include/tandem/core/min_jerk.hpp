#pragma once
// Minimum-jerk point-to-point motion, the profile both the simulated person and the scripted
// teleoperator move with.

#include <Eigen/Core>

namespace tandem {

/// s(u) = 10u^3 - 15u^4 + 6u^5 for u in [0, 1], clamped outside.
[[nodiscard]] double min_jerk(double u);

/// A straight minimum-jerk move from `from` to `to` starting at `start` and lasting `duration`.
struct MinJerkSegment {
  Eigen::Vector3d from = Eigen::Vector3d::Zero();
  Eigen::Vector3d to = Eigen::Vector3d::Zero();
  double start = 0.0;
  double duration = 1.0;

  /// Position at time t (holds `from` before and `to` after the move).
  [[nodiscard]] Eigen::Vector3d at(double t) const;
  /// True once t has reached the end of the move.
  [[nodiscard]] bool done(double t) const { return t >= start + duration; }
};

/// Duration of a minimum-jerk move over `distance` at mean speed `speed`, at least `minimum`.
[[nodiscard]] double move_duration(double distance, double speed, double minimum = 0.3);

}  // namespace tandem
