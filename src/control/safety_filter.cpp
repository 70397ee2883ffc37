#include "tandem/control/safety_filter.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <limits>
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

namespace {

void require_finite_at_least(double value, double least, bool strictly, const char* field,
                             const char* unit) {
  if (!std::isfinite(value) || value < least || (strictly && value == least)) {
    throw ConfigError(fmt::format("{} must be {} {} {}, got {}", field,
                                  strictly ? ">" : ">=", least, unit, value));
  }
}

// `point`, or where the segment from `centre` to it leaves the ball of `radius` around `centre`
Eigen::Vector3d within(const Eigen::Vector3d& point, const Eigen::Vector3d& centre, double radius) {
  const double distance = (point - centre).norm();
  return distance > radius ? Eigen::Vector3d(centre + (point - centre) * (radius / distance))
                           : point;
}

}  // namespace

void SeparationLimits::validate() const {
  require_finite_at_least(protective_distance_m, 0.0, false,
                          "safety.separation.protective_distance_m", "m");
  require_finite_at_least(reaction_time_s, 0.0, false, "safety.separation.reaction_time_s", "s");
  require_finite_at_least(max_deceleration_m_s2, 0.0, true,
                          "safety.separation.max_deceleration_m_s2", "m/s^2");
  require_finite_at_least(min_hand_speed_m_s, 0.0, false, "safety.separation.min_hand_speed_m_s",
                          "m/s");
  require_finite_at_least(unknown_hand_speed_m_s, 0.0, false,
                          "safety.separation.unknown_hand_speed_m_s", "m/s");
  require_finite_at_least(speed_window_s, 0.0, false, "safety.separation.speed_window_s", "s");
}

double SeparationLimits::allowed_speed(double distance_m, double hand_speed_m_s) const {
  const double v_h = std::max(hand_speed_m_s, min_hand_speed_m_s);
  // room left after the intrusion allowance and the hand's approach during the reaction time
  const double room = distance_m - protective_distance_m - v_h * reaction_time_s;
  if (!(room > 0.0)) return 0.0;
  const double a = max_deceleration_m_s2;
  const double b = reaction_time_s + v_h / a;
  return a * (std::sqrt(b * b + 2.0 * room / a) - b);
}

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
  require_finite_at_least(max_linear_speed_m_s, 0.0, true, "safety.max_linear_speed_m_s", "m/s");
  require_finite_at_least(max_angular_speed_rad_s, 0.0, true, "safety.max_angular_speed_rad_s",
                          "rad/s");
  require_finite_at_least(max_gripper_speed_per_s, 0.0, true, "safety.max_gripper_speed_per_s",
                          "per s");
  require_finite_at_least(tracking_bound_m, 0.0, true, "safety.tracking_bound_m", "m");
  separation.validate();
}

nlohmann::json to_json(const SafetyLimits& l, double control_period_s) {
  const SeparationLimits& s = l.separation;
  return {{"workspace_min", {l.workspace_min.x(), l.workspace_min.y(), l.workspace_min.z()}},
          {"workspace_max", {l.workspace_max.x(), l.workspace_max.y(), l.workspace_max.z()}},
          {"max_linear_speed_m_s", l.max_linear_speed_m_s},
          {"max_angular_speed_rad_s", l.max_angular_speed_rad_s},
          {"max_gripper_speed_per_s", l.max_gripper_speed_per_s},
          {"tracking_bound_m", l.tracking_bound_m},
          {"separation",
           {{"enabled", s.enabled},
            {"protective_distance_m", s.protective_distance_m},
            {"reaction_time_s", s.reaction_time_s},
            {"max_deceleration_m_s2", s.max_deceleration_m_s2},
            {"min_hand_speed_m_s", s.min_hand_speed_m_s},
            {"unknown_hand_speed_m_s", s.unknown_hand_speed_m_s},
            {"speed_window_s", s.speed_window_s}}},
          {"per_command",
           {{"control_period_s", control_period_s},
            {"max_step_m", l.max_linear_speed_m_s * control_period_s},
            {"max_rotation_rad", l.max_angular_speed_rad_s * control_period_s},
            {"max_gripper_step", l.max_gripper_speed_per_s * control_period_s}}}};
}

std::string describe(const SafetyLimits& l, double control_period_s) {
  const SeparationLimits& s = l.separation;
  return fmt::format(
      "workspace [{}, {}, {}] .. [{}, {}, {}] m; {} m/s ({:.4f} m per command at {:.3g} Hz), "
      "{} rad/s, gripper {}/s; target at most {} m ahead of the measured arm; separation {}",
      l.workspace_min.x(), l.workspace_min.y(), l.workspace_min.z(), l.workspace_max.x(),
      l.workspace_max.y(), l.workspace_max.z(), l.max_linear_speed_m_s,
      l.max_linear_speed_m_s * control_period_s, 1.0 / control_period_s, l.max_angular_speed_rad_s,
      l.max_gripper_speed_per_s, l.tracking_bound_m,
      s.enabled ? fmt::format("on (stop {} m from a hand, T_r {} s, {} m/s^2)",
                              s.protective_distance_m, s.reaction_time_s, s.max_deceleration_m_s2)
                : std::string("off"));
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
    case SafetyEventKind::kTrackingBound:
      return "tracking-bound";
    case SafetyEventKind::kSeparation:
      return "separation";
    case SafetyEventKind::kHold:
      return "hold";
  }
  return "unknown";
}

SafetyFilter::SafetyFilter(const SafetyLimits& limits, double control_period_s)
    : limits_(limits), period_(control_period_s) {
  limits_.validate();
  require_finite_at_least(period_, 0.0, true, "safety filter: the control period", "s");
}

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
  recent_hands_.clear();
  last_seen_.clear();
  started_ = true;
}

FilteredCommand SafetyFilter::hold(SafetyEventKind reason, std::string detail) {
  if (!started_) throw SafetyError("safety filter: reset() must succeed before hold()");
  return {last_, {{reason, std::move(detail)}}};
}

FilteredCommand SafetyFilter::filter(const StateVector& target) {
  if (!started_) throw SafetyError("safety filter: reset() must succeed before filter()");
  FilteredCommand out = limit_rates(target);
  last_ = out.command;
  return out;
}

FilteredCommand SafetyFilter::filter(const StateVector& target, const MeasuredScene& measured) {
  if (!started_) throw SafetyError("safety filter: reset() must succeed before filter()");
  FilteredCommand out = limit_rates(target);
  bound_to_measurement(out.command, measured, out.events);
  last_ = out.command;
  return out;
}

FilteredCommand SafetyFilter::limit_rates(const StateVector& target) {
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
  const double max_step = max_step_m();
  if (length > max_step) {
    step *= max_step / length;
    out.events.push_back(
        {SafetyEventKind::kStepLimit, fmt::format("step {:.4f} m -> {:.4f} m", length, max_step)});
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
  const double max_rotation = limits_.max_angular_speed_rad_s * period_;
  if (angle > max_rotation) {
    const Eigen::Quaterniond limited = from_q.slerp(max_rotation / angle, to_q);
    c.segment<4>(kQx) << limited.x(), limited.y(), limited.z(), limited.w();
    out.events.push_back({SafetyEventKind::kRotationLimit,
                          fmt::format("rotation {:.4f} rad -> {:.4f} rad", angle, max_rotation)});
  }

  // gripper: range, then rate
  const double g_wanted = c[kGripper];
  const double g_range = std::clamp(g_wanted, 0.0, 1.0);
  const double max_gripper_step = limits_.max_gripper_speed_per_s * period_;
  const double g =
      std::clamp(g_range, last_[kGripper] - max_gripper_step, last_[kGripper] + max_gripper_step);
  if (g != g_wanted) {
    out.events.push_back(
        {SafetyEventKind::kGripperLimit, fmt::format("gripper {} -> {}", g_wanted, g)});
  }
  c[kGripper] = g;

  if (!c.allFinite()) {
    // unreachable with validated limits; a last line of defence all the same
    return hold(SafetyEventKind::kNonFiniteAction, "the filtered command was not finite");
  }
  return out;
}

void SafetyFilter::bound_to_measurement(StateVector& command, const MeasuredScene& measured,
                                        std::vector<SafetyEvent>& events) {
  const Eigen::Vector3d& p = measured.position;
  if (!p.allFinite()) {
    // no measurement to compare with: stay where the last command was
    command.head<3>() = last_.head<3>();
    events.push_back({SafetyEventKind::kNonFiniteObservation, "measured position has NaN/Inf"});
    return;
  }
  const double bound = limits_.tracking_bound_m;
  const Eigen::Vector3d from = last_.head<3>();
  Eigen::Vector3d c = command.head<3>();
  const double last_lead = (from - p).norm();
  if (last_lead > bound) {
    // the arm was displaced (or never followed): bring the target back toward the bound
    c = within(from, p, bound);
    events.push_back(
        {SafetyEventKind::kTrackingBound,
         fmt::format("the last command led the arm by {:.4f} m > {:.4f} m", last_lead, bound)});
  } else if ((c - p).norm() > bound) {
    // go along the step only as far as the bound allows: |from + s (c - from) - p| = bound
    const Eigen::Vector3d a = c - from;
    const Eigen::Vector3d b = from - p;
    const double aa = a.squaredNorm();
    const double ab = a.dot(b);
    const double s =
        (-ab + std::sqrt(std::max(0.0, ab * ab - aa * (b.squaredNorm() - bound * bound)))) / aa;
    events.push_back(
        {SafetyEventKind::kTrackingBound,
         fmt::format("target {:.4f} m ahead of the arm -> {:.4f} m", (c - p).norm(), bound)});
    c = from + std::clamp(s, 0.0, 1.0) * a;
  }
  c = within(c, p, bound);  // rounding
  // a re-anchor moves the target toward the arm, but no faster than the speed limit (a
  // measurement glitch must not become a jump); the segment from the last command stays in the
  // box and, when both ends are within the tracking bound, within it too
  c = within(c, from, max_step_m());

  if (limits_.separation.enabled) limit_separation(c, p, measured, events);
  command.head<3>() = c.cwiseMax(limits_.workspace_min).cwiseMin(limits_.workspace_max);
}

// The separation limit shrinks the target's lead over the arm (along the segment to the arm, so
// the box and the tracking bound still hold) until its part toward every hand is allowed; it is
// strict, so its brake may be a larger step than the speed limit, never one away from the arm.
void SafetyFilter::limit_separation(Eigen::Vector3d& target, const Eigen::Vector3d& arm,
                                    const MeasuredScene& measured,
                                    std::vector<SafetyEvent>& events) {
  const SeparationLimits& limits = limits_.separation;
  const std::span<const Eigen::Vector3d> hands = measured.hands;
  const double now = measured.time;
  // no time, or another number of hands (which is which is unknown): speeds unknown
  const bool timed = std::isfinite(now);
  if (!timed || (!recent_hands_.empty() && recent_hands_.back().hands.size() != hands.size()))
    recent_hands_.clear();
  // fewer hands than were seen: any of them may be the one gone, so all count as lost
  const bool fewer = hands.size() < last_seen_.size();
  double scale = 1.0;
  // scales the lead toward hand `i`, `distance` away along `u` (none: any direction) and
  // approaching at `approach`, to what the limit allows; `unseen`: how long a lost hand is gone
  const auto brake = [&](const std::optional<Eigen::Vector3d>& u, double distance, double approach,
                         std::size_t i, std::optional<double> unseen) {
    const double allowed = limits.allowed_speed(distance, approach) * period_;
    const double lead = u ? (target - arm).dot(*u) : (target - arm).norm();
    if (lead > allowed) {
      scale = std::min(scale, allowed / lead);
      events.push_back(
          {SafetyEventKind::kSeparation,
           fmt::format("hand {}{} at {:.3f} m approaching at {:.2f} m/s: lead toward it {:.4f} m "
                       "-> {:.4f} m",
                       i, unseen ? fmt::format(" (not seen for {:.2f} s)", *unseen) : "", distance,
                       approach, lead, allowed)});
    }
  };
  for (std::size_t i = 0; i < hands.size(); ++i) {
    if (!hands[i].allFinite()) continue;  // lost: below
    const double distance = (hands[i] - arm).norm();
    if (distance <= 1e-9) {
      scale = 0.0;
      events.push_back({SafetyEventKind::kSeparation, fmt::format("hand {} at the arm", i)});
      continue;
    }
    const Eigen::Vector3d u = (hands[i] - arm) / distance;
    brake(u, distance, approach_speed(i, hands[i], u, now), i, std::nullopt);
  }
  // a lost hand may be anywhere its fastest approach reaches from where it was last seen, so
  // also beside the arm: the motion is limited in every direction, as for the nearest point it
  // may be at
  for (std::size_t i = 0; i < last_seen_.size(); ++i) {
    if (!last_seen_[i] || !(fewer || i >= hands.size() || !hands[i].allFinite())) continue;
    const SeenHand& seen = *last_seen_[i];
    const double unseen =
        timed ? std::max(0.0, now - seen.time) : std::numeric_limits<double>::infinity();
    const double reach = (seen.position - arm).norm() - limits.unknown_hand_speed_m_s * unseen;
    brake(std::nullopt, std::max(0.0, reach), limits.unknown_hand_speed_m_s, i, unseen);
  }
  target = arm + scale * (target - arm);

  if (!timed) return;
  if (!fewer) {
    last_seen_.resize(hands.size());
    for (std::size_t i = 0; i < hands.size(); ++i) {
      if (hands[i].allFinite()) last_seen_[i] = SeenHand{hands[i], now};
    }
  }
  recent_hands_.push_back({now, {hands.begin(), hands.end()}});
  while (recent_hands_.size() > 1 && now - recent_hands_.front().time > limits.speed_window_s)
    recent_hands_.pop_front();
}

double SafetyFilter::approach_speed(std::size_t hand, const Eigen::Vector3d& position,
                                    const Eigen::Vector3d& toward_hand, double time) const {
  const SeparationLimits& limits = limits_.separation;
  std::optional<double> fastest;
  for (std::size_t k = 0; k < recent_hands_.size(); ++k) {
    const HandSample& sample = recent_hands_[k];
    const double elapsed = time - sample.time;
    const bool newest = k + 1 == recent_hands_.size();
    if (!(elapsed > 1e-6) || (!newest && elapsed > limits.speed_window_s)) continue;
    const Eigen::Vector3d& before = sample.hands[hand];
    if (!before.allFinite()) continue;
    const double approach = -(position - before).dot(toward_hand) / elapsed;
    fastest = std::max(fastest.value_or(approach), approach);
  }
  return fastest.value_or(limits.unknown_hand_speed_m_s);
}

}  // namespace tandem
