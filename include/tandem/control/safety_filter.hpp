#pragma once
// The last stage before any command leaves tandem: box clamp, rate limits, non-finite guard.

#include <string>
#include <vector>

#include "tandem/core/robot_state.hpp"

namespace tandem {

/// Limits the safety filter enforces on every command.
struct SafetyLimits {
  Eigen::Vector3d workspace_min{-1.0, -1.0, 0.0};  ///< lower corner of the workspace box (m)
  Eigen::Vector3d workspace_max{1.0, 1.0, 1.5};    ///< upper corner of the workspace box (m)
  double max_step_m = 0.05;        ///< largest position change between two commands (m)
  double max_gripper_step = 0.25;  ///< largest gripper change between two commands
  double max_rotation_rad = 0.5;   ///< largest orientation change between two commands (rad)

  /// Throws ConfigError naming the field unless every limit is finite and consistent.
  void validate() const;
};

/// What the safety filter changed or refused.
enum class SafetyEventKind {
  kNonFiniteObservation,   ///< the observation had NaN/Inf: the last safe command was held
  kNonFiniteAction,        ///< the action had NaN/Inf: the last safe command was held
  kWorkspaceClamp,         ///< the target was outside the box and was clamped onto it
  kStepLimit,              ///< the position step was shortened to max_step_m
  kGripperLimit,           ///< the gripper target was clamped to [0, 1] or rate-limited
  kDegenerateOrientation,  ///< the quaternion had (near) zero norm: the last orientation was kept
  kRotationLimit,          ///< the orientation change was shortened to max_rotation_rad
};

/// The name of an event kind, e.g. "non-finite-action".
[[nodiscard]] const char* to_string(SafetyEventKind kind);

/// One intervention of the safety filter.
struct SafetyEvent {
  SafetyEventKind kind;
  std::string detail;  ///< human-readable numbers, for logs
};

/// A command that passed the safety filter, with what the filter did to it.
struct FilteredCommand {
  StateVector command;  ///< absolute target [x y z qx qy qz qw g], always finite and in the box
  std::vector<SafetyEvent> events;
};

/// Makes absolute targets safe: never emits a non-finite value or a position outside the box.
class SafetyFilter {
 public:
  /// Throws ConfigError when the limits are inconsistent.
  explicit SafetyFilter(const SafetyLimits& limits);

  /// Starts from the robot's measured state. Throws SafetyError when it is not finite or outside
  /// the workspace box: there is then no safe command to hold, and the filter refuses to filter
  /// or hold until a reset succeeds.
  void reset(const RobotState& state);
  /// The safe version of `target`: NaN/Inf -> hold, then box clamp, step, rotation and gripper
  /// limits.
  /// Throws SafetyError unless reset() succeeded.
  FilteredCommand filter(const StateVector& target);
  /// The last safe command again, reporting why it is held. Throws SafetyError unless reset()
  /// succeeded.
  FilteredCommand hold(SafetyEventKind reason, std::string detail);
  /// True once reset() has succeeded.
  [[nodiscard]] bool started() const { return started_; }
  /// The last command the filter let through.
  [[nodiscard]] const StateVector& last_command() const { return last_; }
  /// The limits in force.
  [[nodiscard]] const SafetyLimits& limits() const { return limits_; }

 private:
  SafetyLimits limits_;
  StateVector last_ = StateVector::Zero();
  bool started_ = false;
};

}  // namespace tandem
