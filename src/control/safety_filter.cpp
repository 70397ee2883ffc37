#include "tandem/control/safety_filter.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

// q / |q|, or nothing when |q| < 1e-6 or q is not finite; divided by its largest entry first, so
// a finite but huge quaternion normalises instead of overflowing to Inf (and then to zeros)
std::optional<Eigen::Vector4d> unit_quaternion(const Eigen::Vector4d& q) {
  if (!q.allFinite()) return std::nullopt;
  const double largest = q.cwiseAbs().maxCoeff();
  if (!(largest > 0.0)) return std::nullopt;
  const Eigen::Vector4d scaled = q / largest;
  if (!(largest * scaled.norm() >= 1e-6)) return std::nullopt;
  return scaled.normalized();
}

}  // namespace

void SafetyLimits::validate() const {
  // a box beyond 100 m is a typo, and extents near the double range would overflow the step
  if (!workspace_min.allFinite() || !workspace_max.allFinite() ||
      !(workspace_min.array() < workspace_max.array()).all() ||
      workspace_min.cwiseAbs().maxCoeff() > 100.0 || workspace_max.cwiseAbs().maxCoeff() > 100.0) {
    throw ConfigError(fmt::format(
        "safety.workspace_min must be below safety.workspace_max on every axis, both within "
        "100 m of the origin, got "
        "min [{}, {}, {}] max [{}, {}, {}]",
        workspace_min.x(), workspace_min.y(), workspace_min.z(), workspace_max.x(),
        workspace_max.y(), workspace_max.z()));
  }
  if (!std::isfinite(max_step_m) || max_step_m <= 0.0) {
    throw ConfigError(
        fmt::format("safety.max_step_m must be a positive length in metres, got {}", max_step_m));
  }
  if (!std::isfinite(max_gripper_step) || max_gripper_step <= 0.0) {
    throw ConfigError(
        fmt::format("safety.max_gripper_step must be positive, got {}", max_gripper_step));
  }
  if (!std::isfinite(max_rotation_rad) || max_rotation_rad <= 0.0) {
    throw ConfigError(fmt::format(
        "safety.max_rotation_rad must be a positive angle in radians, got {}", max_rotation_rad));
  }
}

const char* to_string(SafetyEventKind kind) {
  switch (kind) {
    case SafetyEventKind::kNonFiniteObservation:
      return "non-finite-observation";
    case SafetyEventKind::kNonFiniteAction:
      return "non-finite-action";
    case SafetyEventKind::kWorkspaceClamp:
      return "workspace-clamp";
    case SafetyEventKind::kStepLimit:
      return "step-limit";
    case SafetyEventKind::kGripperLimit:
      return "gripper-limit";
    case SafetyEventKind::kDegenerateOrientation:
      return "degenerate-orientation";
    case SafetyEventKind::kRotationLimit:
      return "rotation-limit";
  }
  return "unknown";
}

SafetyFilter::SafetyFilter(const SafetyLimits& limits) : limits_(limits) { limits_.validate(); }

void SafetyFilter::reset(const RobotState& state) {
  // nothing is committed until the whole state is known to be safe
  started_ = false;
  StateVector v = state.vector();
  if (!v.allFinite()) {
    throw SafetyError("safety filter: the initial robot state is not finite; refusing to start");
  }
  const Eigen::Vector3d p = v.head<3>();
  if ((p.array() < limits_.workspace_min.array()).any() ||
      (p.array() > limits_.workspace_max.array()).any()) {
    throw SafetyError(fmt::format(
        "safety filter: the robot starts at [{}, {}, {}], outside the workspace box; move it "
        "inside or widen safety.workspace_min/max",
        p.x(), p.y(), p.z()));
  }
  const std::optional<Eigen::Vector4d> q = unit_quaternion(v.segment<4>(kQx));
  if (!q) throw SafetyError("safety filter: the initial orientation quaternion has zero norm");
  v.segment<4>(kQx) = *q;
  v[kGripper] = std::clamp(v[kGripper], 0.0, 1.0);
  last_ = v;
  started_ = true;
}

FilteredCommand SafetyFilter::hold(SafetyEventKind reason, std::string detail) {
  if (!started_) throw SafetyError("safety filter: reset() must succeed before hold()");
  return {last_, {{reason, std::move(detail)}}};
}

FilteredCommand SafetyFilter::filter(const StateVector& target) {
  if (!started_) throw SafetyError("safety filter: reset() must succeed before filter()");
  if (!target.allFinite()) {
    return hold(SafetyEventKind::kNonFiniteAction,
                fmt::format("action [{}] has NaN/Inf", fmt::join(target, ", ")));
  }
  FilteredCommand out{target, {}};
  StateVector& c = out.command;

  // position: the box is a hard limit, so the step limit acts inside it (the box is convex and the
  // last command lies in it, so the shortened step stays inside too)
  const Eigen::Vector3d wanted = c.head<3>();
  const Eigen::Vector3d boxed =
      wanted.cwiseMax(limits_.workspace_min).cwiseMin(limits_.workspace_max);
  if (boxed != wanted) {
    out.events.push_back({SafetyEventKind::kWorkspaceClamp,
                          fmt::format("[{}, {}, {}] -> [{}, {}, {}]", wanted.x(), wanted.y(),
                                      wanted.z(), boxed.x(), boxed.y(), boxed.z())});
  }
  const Eigen::Vector3d from = last_.head<3>();
  Eigen::Vector3d step = boxed - from;
  const double length = step.norm();
  if (length > limits_.max_step_m) {
    step *= limits_.max_step_m / length;
    out.events.push_back({SafetyEventKind::kStepLimit,
                          fmt::format("step {:.4f} m -> {:.4f} m", length, limits_.max_step_m)});
  }
  // clamp again: rounding in from + step may land one ulp outside the box
  c.head<3>() = (from + step).cwiseMax(limits_.workspace_min).cwiseMin(limits_.workspace_max);

  // orientation: unit quaternion, or the last one when the target's is degenerate
  if (const std::optional<Eigen::Vector4d> q = unit_quaternion(c.segment<4>(kQx))) {
    c.segment<4>(kQx) = *q;
  } else {
    out.events.push_back({SafetyEventKind::kDegenerateOrientation,
                          fmt::format("quaternion norm {}", c.segment<4>(kQx).norm())});
    c.segment<4>(kQx) = last_.segment<4>(kQx);
  }
  // then its rate: at most max_rotation_rad from the last command, along the shorter arc (q and
  // -q are the same orientation)
  const Eigen::Quaterniond from_q(last_[kQw], last_[kQx], last_[kQy], last_[kQz]);
  const Eigen::Quaterniond to_q(c[kQw], c[kQx], c[kQy], c[kQz]);
  const double angle = from_q.angularDistance(to_q);
  if (angle > limits_.max_rotation_rad) {
    const Eigen::Quaterniond limited = from_q.slerp(limits_.max_rotation_rad / angle, to_q);
    c.segment<4>(kQx) << limited.x(), limited.y(), limited.z(), limited.w();
    out.events.push_back(
        {SafetyEventKind::kRotationLimit,
         fmt::format("rotation {:.4f} rad -> {:.4f} rad", angle, limits_.max_rotation_rad)});
  }

  // gripper: range, then rate
  const double g_wanted = c[kGripper];
  const double g_range = std::clamp(g_wanted, 0.0, 1.0);
  const double g = std::clamp(g_range, last_[kGripper] - limits_.max_gripper_step,
                              last_[kGripper] + limits_.max_gripper_step);
  if (g != g_wanted) {
    out.events.push_back(
        {SafetyEventKind::kGripperLimit, fmt::format("gripper {} -> {}", g_wanted, g)});
  }
  c[kGripper] = g;

  if (!c.allFinite()) {
    // unreachable with validated limits; a last line of defence all the same
    return hold(SafetyEventKind::kNonFiniteAction, "the filtered command was not finite");
  }
  last_ = c;
  return out;
}

}  // namespace tandem
