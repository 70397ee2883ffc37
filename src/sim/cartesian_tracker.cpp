#include "tandem/sim/cartesian_tracker.hpp"

#include <algorithm>
#include <cmath>

namespace tandem::sim {

void CartesianTracker::reset(const Eigen::Vector3d& position) {
  position_ = position;
  velocity_.setZero();
}

const Eigen::Vector3d& CartesianTracker::update(const Eigen::Vector3d& target, double dt) {
  const Eigen::Vector3d error = target - position_;
  const double distance = error.norm();
  // the fastest speed from which the point can still brake to rest at the target
  const double speed = std::min(limits_.max_speed, std::sqrt(2.0 * limits_.max_accel * distance));
  const Eigen::Vector3d wanted =
      distance > 1e-12 ? Eigen::Vector3d(error * (speed / distance)) : Eigen::Vector3d::Zero();
  Eigen::Vector3d dv = wanted - velocity_;
  const double max_dv = limits_.max_accel * dt;
  if (dv.norm() > max_dv) dv *= max_dv / dv.norm();
  velocity_ += dv;
  const Eigen::Vector3d next = position_ + velocity_ * dt;
  if ((target - next).dot(error) <= 0.0 && velocity_.norm() <= limits_.max_accel * dt) {
    // slow enough to stop within this step: stop on the target
    velocity_.setZero();
    position_ = target;
  } else {
    position_ = next;
  }
  return position_;
}

}  // namespace tandem::sim
