#pragma once
// The robot side of the control loop: what an arm (or the simulator) must provide.

#include <string>
#include <vector>

#include "tandem/runtime/chunk_policy.hpp"

namespace tandem {

/// What the robot reports after waiting for the next tick.
enum class RobotStatus {
  kRunning,    ///< carry on
  kRestarted,  ///< its state was put back (an experimenter reset): the controller starts over
  kFinished,   ///< the episode is over (task done, time limit, operator stop)
};

/// A robot as the Controller drives it; every quantity in SI units and the robot's base frame
/// (docs/robot.md). Implementations: SimRobot (the simulator), or an adapter to a real arm.
class Robot {
 public:
  virtual ~Robot() = default;
  /// The newest measurement; its `time` is when it was taken, on now()'s clock. Cameras named by
  /// set_cameras() must be in `images` or `deferred_images`; hands only where a tracker sees them.
  [[nodiscard]] virtual ObservationFrame observe() = 0;
  /// One absolute target [x y z qx qy qz qw g] for the arm's own controller to track until the
  /// next command. The Controller only ever sends finite targets inside the safety limits.
  virtual void command(const StateVector& target) = 0;
  /// Seconds on a monotonic clock (the simulator's time for a SimRobot).
  [[nodiscard]] virtual double now() = 0;
  /// Returns once now() >= `time`: a real robot sleeps, a simulated one steps its physics.
  virtual RobotStatus wait_until(double time) = 0;
  /// Emergency stop through the robot (brakes, or its own protective stop); the Controller calls
  /// it when it cannot go on, e.g. when the policy thread failed. Must not throw.
  virtual void emergency_stop(const std::string& reason) noexcept = 0;
  /// The cameras observe() must deliver, each at its size (an adapter to a real camera resizes
  /// or crops to it); throws ConfigError for a camera or size it cannot deliver.
  virtual void set_cameras(const std::vector<Camera>& cameras) = 0;
};

}  // namespace tandem
