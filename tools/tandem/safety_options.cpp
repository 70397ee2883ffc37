#include "safety_options.hpp"

namespace tandem::cli {

SafetyLimits SafetyOptions::apply() const {
  SafetyLimits l = limits;
  l.workspace_min = Eigen::Vector3d(workspace_min.data());
  l.workspace_max = Eigen::Vector3d(workspace_max.data());
  if (no_separation) l.separation.enabled = false;
  return l;
}

void add_safety_options(CLI::App& command, SafetyOptions& o) {
  command
      .add_option("--workspace-min", o.workspace_min,
                  "safety box, lower corner x,y,z in the robot base frame (m)")
      ->expected(3)
      ->delimiter(',')
      ->capture_default_str();
  command.add_option("--workspace-max", o.workspace_max, "safety box, upper corner x,y,z (m)")
      ->expected(3)
      ->delimiter(',')
      ->capture_default_str();
  command
      .add_option("--max-speed", o.limits.max_linear_speed_m_s,
                  "largest tool centre point speed, command to command (m/s)")
      ->capture_default_str();
  command
      .add_option("--max-angular-speed", o.limits.max_angular_speed_rad_s,
                  "largest orientation rate (rad/s)")
      ->capture_default_str();
  command
      .add_option("--max-gripper-speed", o.limits.max_gripper_speed_per_s,
                  "largest gripper opening rate (full range per s)")
      ->capture_default_str();
  command
      .add_option("--tracking-bound", o.limits.tracking_bound_m,
                  "the target never leads the measured position by more (m)")
      ->capture_default_str();
  command
      .add_option("--protective-distance", o.limits.separation.protective_distance_m,
                  "separation limit: no motion toward a hand closer than this (m)")
      ->capture_default_str();
  command.add_flag("--no-separation", o.no_separation,
                   "no speed and separation monitoring of the person's hands");
}

}  // namespace tandem::cli
