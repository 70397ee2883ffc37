#include "tandem/sim/teleoperator.hpp"

#include <fmt/format.h>

#include "src/sim/teleoperators.hpp"
#include "tandem/core/error.hpp"

namespace tandem::sim {

const char* to_string(TeleopPhase phase) {
  switch (phase) {
    case TeleopPhase::kHome:
      return "home";
    case TeleopPhase::kFetch:
      return "fetch";
    case TeleopPhase::kCarry:
      return "carry";
    case TeleopPhase::kWait:
      return "wait";
    case TeleopPhase::kDeliver:
      return "deliver";
    case TeleopPhase::kRetreat:
      return "retreat";
    case TeleopPhase::kReceive:
      return "receive";
    case TeleopPhase::kReturn:
      return "return";
    case TeleopPhase::kDone:
      return "done";
    case TeleopPhase::kPlace:
      return "place";
  }
  return "unknown";
}

std::unique_ptr<Teleoperator> make_teleoperator(const std::string& task,
                                                const TeleoperatorConfig& config) {
  if (task == "mini-chair") return std::make_unique<MiniChairTeleoperator>(config);
  if (task == "abstract-assembly") return std::make_unique<AbstractAssemblyTeleoperator>(config);
  if (task == "radio") return std::make_unique<RadioTeleoperator>(config);
  throw ConfigError(fmt::format("no teleoperator for task '{}'", task));
}

Teleoperator::Teleoperator(const TeleoperatorConfig& config) : config_(config) {}

void Teleoperator::reset(std::uint64_t seed, const Observation& first, const Env& env) {
  rng_ = Rng(seed);
  homes_.clear();
  half_heights_.clear();
  half_lengths_.clear();
  for (const ObjectSpec& o : env.scene().spec().objects) {
    homes_.push_back(o.home);
    half_heights_.push_back(o.half_size.z());
    half_lengths_.push_back(o.half_size.x());
  }
  waypoints_.clear();
  segment_active_ = false;
  dwell_until_ = -1.0;
  command_ = first.robot.pose.position;
  gripper_ = first.robot.gripper > 0.5 ? 1.0 : 0.0;
  react_at_ = -1.0;
  miss_next_grasp_ = rng_.uniform() < config_.miss_probability;
  miss_unnoticed_ = false;
  phase_ = TeleopPhase::kHome;
  start(env);
}

Eigen::Vector3d Teleoperator::noise() {
  return {config_.noise * rng_.normal(), config_.noise * rng_.normal(),
          0.5 * config_.noise * rng_.normal()};
}

void Teleoperator::plan(std::vector<Waypoint> waypoints, double now) {
  waypoints_.assign(waypoints.begin(), waypoints.end());
  segment_active_ = false;
  dwell_until_ = now;
}

bool Teleoperator::moving(double now) {
  while (true) {
    if (segment_active_) {
      command_ = segment_.at(now);
      if (!segment_.done(now)) return true;
      segment_active_ = false;
      gripper_ = segment_gripper_;
    }
    if (now < dwell_until_) return true;
    if (waypoints_.empty()) return false;
    Waypoint w = waypoints_.front();
    waypoints_.pop_front();
    if (w.noisy) w.position += noise();
    const double distance = (w.position - command_).norm();
    segment_ = {command_, w.position, now, move_duration(distance, config_.speed, 0.3)};
    segment_gripper_ = w.gripper;
    segment_active_ = distance > 1e-9;
    if (!segment_active_) gripper_ = w.gripper;
    dwell_until_ = segment_.start + (segment_active_ ? segment_.duration : 0.0) + w.dwell;
    if (!segment_active_ && w.dwell <= 0.0) continue;
    if (segment_active_) command_ = segment_.at(now);
    return true;
  }
}

std::vector<Teleoperator::Waypoint> Teleoperator::fetch_waypoints(int object,
                                                                  bool may_go_unnoticed) {
  constexpr double kAbove = 0.12;
  constexpr double kLift = 0.15;
  const Eigen::Vector2d home = homes_[static_cast<std::size_t>(object)];
  const double z = half_heights_[static_cast<std::size_t>(object)];
  Eigen::Vector3d grasp(home.x(), home.y(), z);
  bool miss = miss_next_grasp_;
  miss_next_grasp_ = false;
  if (!miss && may_go_unnoticed && rng_.chance(config_.unnoticed_miss_probability)) {
    miss = true;
    miss_unnoticed_ = true;
  }
  if (miss) {
    // a grasp aimed beside the item: the fingers close on nothing and it tries again
    grasp.x() += half_lengths_[static_cast<std::size_t>(object)] + 0.02;
  }
  return {{Eigen::Vector3d(grasp.x(), grasp.y(), kAbove), 1.0, 0.0, true},
          {grasp, 1.0, 0.1, false},
          {grasp, 0.0, 0.35, false},
          {Eigen::Vector3d(grasp.x(), grasp.y(), kLift), 0.0, 0.1, true}};
}

std::vector<Teleoperator::Waypoint> Teleoperator::regrasp_waypoints(int object) {
  std::vector<Waypoint> retry = {{command_, 1.0, 0.3, false}};
  for (const Waypoint& w : fetch_waypoints(object)) retry.push_back(w);
  return retry;
}

std::vector<Teleoperator::Waypoint> Teleoperator::place_waypoints(
    const Eigen::Vector3d& rest) const {
  const Eigen::Vector3d above(rest.x(), rest.y(), 0.12);
  const Eigen::Vector3d release = rest + Eigen::Vector3d(0.0, 0.0, 0.004);
  return {{above, 0.0, 0.0, true},
          {release, 0.0, 0.1, false},
          {release, 1.0, 0.3, false},
          {above, 1.0, 0.0, true}};
}

bool Teleoperator::react(bool seen, double now) {
  if (!seen) {
    react_at_ = -1.0;
    return false;
  }
  if (react_at_ < 0.0) {
    react_at_ = now + config_.reaction.low +
                (config_.reaction.high - config_.reaction.low) * rng_.uniform();
  }
  if (now < react_at_) return false;
  react_at_ = -1.0;
  return true;
}

bool Teleoperator::holding(const Observation& o, int object) const {
  return (o.objects[static_cast<std::size_t>(object)].position - o.robot.pose.position).norm() <
         0.03;
}

StateVector Teleoperator::act(const Observation& o) {
  if (!moving(o.time)) {
    decide(o, o.time);
    moving(o.time);
  }
  StateVector action;
  action << command_, 0.0, 0.0, 0.0, 1.0, gripper_;
  return action;
}

}  // namespace tandem::sim
