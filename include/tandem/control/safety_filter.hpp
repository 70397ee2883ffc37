#pragma once
// The last stage before any command leaves tandem: box clamp, speed limits in SI units converted
// per control tick, a tracking bound to the measured pose, speed and separation monitoring of the
// person's hands (ISO/TS 15066), and a non-finite guard.

#include <deque>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "tandem/core/robot_state.hpp"

namespace tandem {

/// Speed and separation monitoring after ISO/TS 15066 (clause 5.5.4): the speed toward a hand is
/// limited so that the robot can stop before the protective distance, counting the hand's own
/// approach during the reaction and stopping time. Inside the protective distance the allowed
/// speed toward that hand is zero.
struct SeparationLimits {
  bool enabled = true;
  double protective_distance_m = 0.04;  ///< C + Z_d + Z_r: intrusion and position uncertainties (m)
  double reaction_time_s = 0.1;         ///< T_r: from a hand's measurement to the arm braking (s)
  double max_deceleration_m_s2 = 2.0;   ///< a: the arm's braking deceleration (m/s^2)
  double min_hand_speed_m_s = 0.0;      ///< floor under a hand's measured approach speed (m/s)
  /// Assumed approach speed while a hand's speed is unknown (the first measurement after a
  /// reset, or when the number of hands changed) and of a hand the tracker lost: ISO 13855's
  /// 1.6 m/s walking speed.
  double unknown_hand_speed_m_s = 1.6;
  /// A hand's approach speed is the largest over its samples of this last window (s), each
  /// against the newest, and at least over the one before: a tracker slower than the control
  /// rate repeats samples, which must not read as a hand standing still, nor one noisy sample
  /// as a hand moving away.
  double speed_window_s = 0.3;

  /// Throws ConfigError naming the field unless every value is finite and in range.
  void validate() const;
  /// The largest speed toward a hand `distance_m` away that approaches at `hand_speed_m_s` (m/s):
  /// the v_r solving S_p = v_h (T_r + T_s) + v_r T_r + v_r^2 / (2a) + C with T_s = v_r / a.
  [[nodiscard]] double allowed_speed(double distance_m, double hand_speed_m_s) const;
};

/// Limits the safety filter enforces on every command; speeds are per second and converted to
/// the control period by the filter. Set fields by name, e.g.
/// `SafetyLimits{.max_linear_speed_m_s = 0.5, .tracking_bound_m = 0.05}`.
struct SafetyLimits {
  Eigen::Vector3d workspace_min{-1.0, -1.0, 0.0};  ///< lower corner of the workspace box (m)
  Eigen::Vector3d workspace_max{1.0, 1.0, 1.5};    ///< upper corner of the workspace box (m)
  double max_linear_speed_m_s = 1.0;               ///< tool centre point, command to command (m/s)
  double max_angular_speed_rad_s = 1.5;            ///< orientation, command to command (rad/s)
  double max_gripper_speed_per_s = 5.0;            ///< gripper opening (a 0..1 range) per second
  /// The command never leads the measured position by more than this (m); beyond it the target
  /// stops at the bound (the robot holds there until the arm catches up).
  double tracking_bound_m = 0.10;
  SeparationLimits separation{};  ///< speed toward the person's hands

  /// Throws ConfigError naming the field unless every limit is finite and consistent.
  void validate() const;
};

/// The limits as announced by `tandem serve` and `tandem run`: every field in SI units, plus what
/// they allow per command at `control_period_s` (per_command: max_step_m, max_rotation_rad,
/// max_gripper_step, control_period_s).
[[nodiscard]] nlohmann::json to_json(const SafetyLimits& limits, double control_period_s);

/// One line for logs, e.g. "1.00 m/s (0.067 m per command at 15 Hz), 1.50 rad/s, ...".
[[nodiscard]] std::string describe(const SafetyLimits& limits, double control_period_s);

/// What the safety filter changed or refused.
enum class SafetyEventKind {
  kNonFiniteObservation,   ///< the observation had NaN/Inf: the last safe command was held
  kNonFiniteAction,        ///< the action had NaN/Inf: the last safe command was held
  kWorkspaceClamp,         ///< the target was outside the box and was clamped onto it
  kStepLimit,              ///< the position step was shortened to the linear speed limit
  kGripperLimit,           ///< the gripper target was clamped to [0, 1] or rate-limited
  kDegenerateOrientation,  ///< the quaternion had (near) zero norm: the last orientation was kept
  kRotationLimit,          ///< the orientation change was shortened to the angular speed limit
  kTrackingBound,          ///< the target would have led the measured position too far
  kSeparation,             ///< the motion toward a hand was slowed by the separation limit
  kHold,                   ///< the controller held the last command (stale input, clock, ...)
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

/// What the robot measured at this tick, for the limits that compare with it.
struct MeasuredScene {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< measured tool centre point (m)
  /// The person's hands (empty: no tracker reports any), in the same order at every tick.
  std::span<const Eigen::Vector3d> hands;
  double time = 0.0;  ///< when it was measured (s); the hands' speeds come from its differences
};

/// Makes absolute targets safe: never emits a non-finite value or a position outside the box,
/// nor a step beyond the per-tick limits.
class SafetyFilter {
 public:
  /// `control_period_s` converts the speed limits to steps. Throws ConfigError when the limits
  /// are inconsistent or the period is not positive.
  SafetyFilter(const SafetyLimits& limits, double control_period_s);

  /// Starts from the robot's measured state. Throws SafetyError when it is not finite or outside
  /// the workspace box: there is then no safe command to hold, and the filter refuses to filter
  /// or hold until a reset succeeds.
  void reset(const RobotState& state);
  /// The safe version of `target` from the last command alone: NaN/Inf -> hold, then box clamp,
  /// step, rotation and gripper limits. For a planner without a measurement (the server's future
  /// rows). Throws SafetyError unless reset() succeeded.
  FilteredCommand filter(const StateVector& target);
  /// As filter(target), then the tracking bound to `measured.position` and the separation limit
  /// to its hands. Throws SafetyError unless reset() succeeded.
  FilteredCommand filter(const StateVector& target, const MeasuredScene& measured);
  /// The last safe command again, reporting why it is held. Throws SafetyError unless reset()
  /// succeeded.
  FilteredCommand hold(SafetyEventKind reason, std::string detail);
  /// True once reset() has succeeded.
  [[nodiscard]] bool started() const { return started_; }
  /// The last command the filter let through.
  [[nodiscard]] const StateVector& last_command() const { return last_; }
  /// The limits in force.
  [[nodiscard]] const SafetyLimits& limits() const { return limits_; }
  /// Seconds per command.
  [[nodiscard]] double control_period() const { return period_; }
  /// Largest position step per command (m): max_linear_speed_m_s x the control period.
  [[nodiscard]] double max_step_m() const { return limits_.max_linear_speed_m_s * period_; }

 private:
  FilteredCommand limit_rates(const StateVector& target);
  void bound_to_measurement(StateVector& command, const MeasuredScene& measured,
                            std::vector<SafetyEvent>& events);

  void limit_separation(Eigen::Vector3d& target, const Eigen::Vector3d& arm,
                        const MeasuredScene& measured, std::vector<SafetyEvent>& events);
  [[nodiscard]] double approach_speed(std::size_t hand, const Eigen::Vector3d& position,
                                      const Eigen::Vector3d& toward_hand, double time) const;

  SafetyLimits limits_;
  double period_;
  StateVector last_ = StateVector::Zero();
  bool started_ = false;
  struct HandSample {
    double time;
    std::vector<Eigen::Vector3d> hands;
  };
  std::deque<HandSample> recent_hands_;  ///< the last speed_window_s, one number of hands
  struct SeenHand {
    Eigen::Vector3d position;
    double time;
  };
  /// each hand's newest finite sample, for a hand lost since (NaN, or no longer reported)
  std::vector<std::optional<SeenHand>> last_seen_;
};

}  // namespace tandem
