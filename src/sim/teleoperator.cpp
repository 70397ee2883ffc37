#include "tandem/sim/teleoperator.hpp"

#include <algorithm>
#include <cmath>

namespace tandem::sim {

namespace {

using mini_chair::layout;

constexpr double kAbove = 0.12;  // approach height over a tray
constexpr double kLift = 0.15;
constexpr double kHandReach = 0.25;  // a hand this close to the robot (y) is held out

Eigen::Vector3d hand_axis(const EePose& hand) {
  return hand.orientation * Eigen::Vector3d::UnitZ();
}

int receiving_hand(int object) {
  return object == mini_chair::kSeatScrewdriver || object == mini_chair::kBackScrewdriver ? 1 : 0;
}

}  // namespace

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
  }
  return "unknown";
}

Teleoperator::Teleoperator(const TeleoperatorConfig& config) : config_(config) {}

void Teleoperator::reset(std::uint64_t seed, const Observation& first, const Env& env) {
  rng_ = Rng(seed);
  homes_.clear();
  half_heights_.clear();
  for (const ObjectSpec& o : env.scene().spec().objects) {
    homes_.push_back(o.home);
    half_heights_.push_back(o.half_size.z());
  }
  waypoints_.clear();
  segment_active_ = false;
  dwell_until_ = -1.0;
  command_ = first.robot.pose.position;
  gripper_ = first.robot.gripper > 0.5 ? 1.0 : 0.0;
  deliveries_.clear();
  parts_done_.clear();
  carrying_ = -1;
  receiving_ = -1;
  returns_left_ = 2;
  react_at_ = -1.0;
  seen_since_ = -1.0;
  miss_next_grasp_ = rng_.uniform() < config_.miss_probability;
  phase_ = TeleopPhase::kHome;
  if (env.options().idle) {
    // idle trial: it holds the tool at the waiting pose and never sees a signal
    carrying_ = mini_chair::kSeatScrewdriver;
    deliveries_.push_back(carrying_);
    phase_ = TeleopPhase::kWait;
  }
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

std::vector<Teleoperator::Waypoint> Teleoperator::fetch_waypoints(int object) {
  const Eigen::Vector2d home = homes_[static_cast<std::size_t>(object)];
  const double z = half_heights_[static_cast<std::size_t>(object)];
  Eigen::Vector3d grasp(home.x(), home.y(), z);
  if (miss_next_grasp_) {
    // a grasp aimed beside the item: the fingers close on nothing and it tries again
    grasp.x() += object == mini_chair::kSeatScrewdriver || object == mini_chair::kBackScrewdriver
                     ? 0.07
                     : 0.045;
    miss_next_grasp_ = false;
  }
  return {{Eigen::Vector3d(grasp.x(), grasp.y(), kAbove), 1.0, 0.0, true},
          {grasp, 1.0, 0.1, false},
          {grasp, 0.0, 0.35, false},
          {Eigen::Vector3d(grasp.x(), grasp.y(), kLift), 0.0, 0.1, true}};
}

std::vector<Teleoperator::Waypoint> Teleoperator::receive_waypoints(
    const Eigen::Vector3d& item) const {
  // from above and a little on the robot's side, open, then close on the item's centre
  return {{item + Eigen::Vector3d(0.0, -0.03, 0.07), 1.0, 0.0, false},
          {item, 1.0, 0.1, false},
          {item, 0.0, 0.35, false}};
}

void Teleoperator::start_fetch(int object, double now) {
  plan(fetch_waypoints(object), now);
  carrying_ = object;
  phase_ = TeleopPhase::kFetch;
}

std::optional<int> Teleoperator::visible_part(const Observation& o) const {
  const double mean_x = 0.5 * (o.hands[0].position.x() + o.hands[1].position.x());
  for (int part : {mini_chair::kSeat, mini_chair::kBack}) {
    const Eigen::Vector3d& mount = layout().mount[part];
    const bool over = o.hands[0].position.y() > 0.22 && o.hands[1].position.y() > 0.22 &&
                      o.hands[0].position.z() < 0.12 && o.hands[1].position.z() < 0.12 &&
                      std::abs(mean_x - mount.x()) < 0.04;
    if (over) return part;
  }
  return std::nullopt;
}

bool Teleoperator::hand_ready(const Observation& o, int hand) const {
  return hand_axis(o.hands[hand]).z() < -0.5 && o.hands[hand].position.y() < kHandReach;
}

bool Teleoperator::hand_gripping(const Observation& o, int hand) const {
  return hand_ready(o, hand) && std::abs(hand_axis(o.hands[hand]).y()) > 0.25;
}

bool Teleoperator::handing_back(const Observation& o, int hand) const {
  // held out all the way: the offer ends at the person's reach (at most 0.13 m)
  return std::abs(hand_axis(o.hands[hand]).z()) < 0.5 && o.hands[hand].position.y() < 0.16;
}

bool Teleoperator::holding(const Observation& o, int object) const {
  return (o.objects[static_cast<std::size_t>(object)].position - o.robot.pose.position).norm() <
         0.03;
}

StateVector Teleoperator::act(const Observation& o) {
  const double now = o.time;
  // a reaction: the first time a condition is seen, act on it a human-like delay later
  const auto react = [&](bool seen) {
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
  };

  if (!moving(now)) {
    switch (phase_) {
      case TeleopPhase::kHome:
        if (!deliveries_.empty()) {
          start_fetch(deliveries_.front(), now);
        } else if (parts_done_.size() < 2) {
          const std::optional<int> part = visible_part(o);
          const bool fresh =
              part && std::find(parts_done_.begin(), parts_done_.end(), *part) == parts_done_.end();
          if (react(fresh)) {
            parts_done_.push_back(*part);
            deliveries_ = {mini_chair::screwdriver_for(*part), mini_chair::bolts_for(*part)};
            start_fetch(deliveries_.front(), now);
          }
        } else if (returns_left_ > 0) {
          if (react(handing_back(o, 1))) {
            // the item the right hand holds out
            int item = -1;
            double best = 0.12;
            for (std::size_t i = 0; i < o.objects.size(); ++i) {
              const double d = (o.objects[i].position - o.hands[1].position).norm();
              if (d < best) {
                best = d;
                item = static_cast<int>(i);
              }
            }
            if (item >= 0) {
              receiving_ = item;
              plan(receive_waypoints(o.objects[static_cast<std::size_t>(item)].position), now);
              phase_ = TeleopPhase::kReceive;
            }
          }
        } else {
          phase_ = TeleopPhase::kDone;
        }
        break;
      case TeleopPhase::kFetch:
        if (holding(o, carrying_)) {
          plan({{layout().wait_pose, 0.0, 0.0, true}}, now);
          phase_ = TeleopPhase::kCarry;
        } else {
          // missed: open, and grasp again
          std::vector<Waypoint> retry = {{command_, 1.0, 0.3, false}};
          for (const Waypoint& w : fetch_waypoints(carrying_)) retry.push_back(w);
          plan(std::move(retry), now);
        }
        break;
      case TeleopPhase::kCarry:
        // exactly on the waiting pose, so that waiting is perfectly still
        plan({{layout().wait_pose, 0.0, 0.0, false}}, now);
        phase_ = TeleopPhase::kWait;
        break;
      case TeleopPhase::kWait: {
        const int hand = receiving_hand(carrying_);
        if (react(hand_ready(o, hand))) {
          const Eigen::Vector3d palm = o.hands[hand].position;
          plan({{palm + Eigen::Vector3d(0.0, -0.02, 0.05), 0.0, 0.0, false}}, now);
          phase_ = TeleopPhase::kDeliver;
        }
        break;
      }
      case TeleopPhase::kDeliver: {
        const int hand = receiving_hand(carrying_);
        if (react(hand_gripping(o, hand))) {
          plan({{command_, 1.0, 0.4, false},
                {command_ + Eigen::Vector3d(0.0, -0.05, 0.05), 1.0, 0.0, true},
                {layout().robot_home, 1.0, 0.0, true}},
               now);
          phase_ = TeleopPhase::kRetreat;
        }
        break;
      }
      case TeleopPhase::kRetreat:
        if (!deliveries_.empty()) deliveries_.pop_front();
        carrying_ = -1;
        phase_ = TeleopPhase::kHome;
        if (!deliveries_.empty()) start_fetch(deliveries_.front(), now);  // fetch ahead
        break;
      case TeleopPhase::kReceive: {
        if (!holding(o, receiving_)) {
          // not in the gripper: open and go for it again where it is now
          std::vector<Waypoint> retry = {{command_, 1.0, 0.3, false}};
          for (const Waypoint& w :
               receive_waypoints(o.objects[static_cast<std::size_t>(receiving_)].position)) {
            retry.push_back(w);
          }
          plan(std::move(retry), now);
          break;
        }
        const bool released =
            (o.hands[1].position - o.objects[static_cast<std::size_t>(receiving_)].position)
                    .norm() > 0.09 ||
            !handing_back(o, 1);
        if (released) {
          const Eigen::Vector2d home = homes_[static_cast<std::size_t>(receiving_)];
          const double z = half_heights_[static_cast<std::size_t>(receiving_)] + 0.004;
          plan({{command_ + Eigen::Vector3d(0.0, -0.05, 0.06), 0.0, 0.0, true},
                {Eigen::Vector3d(home.x(), home.y(), kAbove), 0.0, 0.0, true},
                {Eigen::Vector3d(home.x(), home.y(), z), 0.0, 0.1, false},
                {Eigen::Vector3d(home.x(), home.y(), z), 1.0, 0.3, false},
                {Eigen::Vector3d(home.x(), home.y(), kAbove), 1.0, 0.0, true},
                {layout().robot_home, 1.0, 0.0, true}},
               now);
          phase_ = TeleopPhase::kReturn;
        }
        break;
      }
      case TeleopPhase::kReturn:
        --returns_left_;
        receiving_ = -1;
        phase_ = returns_left_ > 0 ? TeleopPhase::kHome : TeleopPhase::kDone;
        break;
      case TeleopPhase::kDone:
        break;
    }
    moving(now);
  }
  StateVector action;
  action << command_, 0.0, 0.0, 0.0, 1.0, gripper_;
  return action;
}

}  // namespace tandem::sim
