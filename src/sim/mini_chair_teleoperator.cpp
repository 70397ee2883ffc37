#include <algorithm>
#include <cmath>

#include "src/sim/teleoperators.hpp"

namespace tandem::sim {

namespace {

constexpr double kHandReach = 0.25;  // a hand this close to the robot (y) is held out

Eigen::Vector3d hand_axis(const EePose& hand) {
  return hand.orientation * Eigen::Vector3d::UnitZ();
}

int receiving_hand(int object) {
  return object == MiniChair::kSeatScrewdriver || object == MiniChair::kBackScrewdriver ? 1 : 0;
}

}  // namespace

void MiniChairTeleoperator::start(const Env& env) {
  layout_ = env.task().layout();
  deliveries_.clear();
  parts_done_.clear();
  carrying_ = -1;
  receiving_ = -1;
  returns_left_ = 2;
  if (env.options().idle) {
    // idle trial: it holds the tool at the waiting pose and never sees a signal
    carrying_ = env.task().idle_item();
    deliveries_.push_back(carrying_);
    phase_ = TeleopPhase::kWait;
  }
}

void MiniChairTeleoperator::start_fetch(int object, double now) {
  plan(fetch_waypoints(object), now);
  carrying_ = object;
  phase_ = TeleopPhase::kFetch;
}

std::vector<Teleoperator::Waypoint> MiniChairTeleoperator::receive_waypoints(
    const Eigen::Vector3d& item) const {
  // from above and a little on the robot's side, open, then close on the item's centre
  return {{item + Eigen::Vector3d(0.0, -0.03, 0.07), 1.0, 0.0, false},
          {item, 1.0, 0.1, false},
          {item, 0.0, 0.35, false}};
}

std::optional<int> MiniChairTeleoperator::visible_part(const Observation& o) const {
  const double mean_x = 0.5 * (o.hands[0].position.x() + o.hands[1].position.x());
  for (int part : {MiniChair::kSeat, MiniChair::kBack}) {
    const bool over = o.hands[0].position.y() > 0.22 && o.hands[1].position.y() > 0.22 &&
                      o.hands[0].position.z() < 0.12 && o.hands[1].position.z() < 0.12 &&
                      std::abs(mean_x - MiniChair::mount(part).x()) < 0.04;
    if (over) return part;
  }
  return std::nullopt;
}

bool MiniChairTeleoperator::hand_ready(const Observation& o, int hand) const {
  return hand_axis(o.hands[hand]).z() < -0.5 && o.hands[hand].position.y() < kHandReach;
}

bool MiniChairTeleoperator::hand_gripping(const Observation& o, int hand) const {
  return hand_ready(o, hand) && std::abs(hand_axis(o.hands[hand]).y()) > 0.25;
}

bool MiniChairTeleoperator::handing_back(const Observation& o, int hand) const {
  // held out all the way: the offer ends at the person's reach (at most about 0.15 m)
  return std::abs(hand_axis(o.hands[hand]).z()) < 0.5 && o.hands[hand].position.y() < 0.17;
}

void MiniChairTeleoperator::decide(const Observation& o, double now) {
  switch (phase_) {
    case TeleopPhase::kHome:
      if (!deliveries_.empty()) {
        start_fetch(deliveries_.front(), now);
      } else if (parts_done_.size() < 2) {
        const std::optional<int> part = visible_part(o);
        const bool fresh =
            part && std::find(parts_done_.begin(), parts_done_.end(), *part) == parts_done_.end();
        if (react(fresh, now)) {
          parts_done_.push_back(*part);
          deliveries_ = {MiniChair::screwdriver_for(*part), MiniChair::bolts_for(*part)};
          start_fetch(deliveries_.front(), now);
        }
      } else if (returns_left_ > 0) {
        if (react(handing_back(o, 1), now)) {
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
        plan({{layout_.wait_pose, 0.0, 0.0, true}}, now);
        phase_ = TeleopPhase::kCarry;
      } else {
        // missed: open, and grasp again
        plan(regrasp_waypoints(carrying_), now);
      }
      break;
    case TeleopPhase::kCarry:
      // exactly on the waiting pose, so that waiting is perfectly still
      plan({{layout_.wait_pose, 0.0, 0.0, false}}, now);
      phase_ = TeleopPhase::kWait;
      break;
    case TeleopPhase::kWait: {
      const int hand = receiving_hand(carrying_);
      if (react(hand_ready(o, hand), now)) {
        const Eigen::Vector3d palm = o.hands[hand].position;
        plan({{palm + Eigen::Vector3d(0.0, -0.02, 0.05), 0.0, 0.0, false}}, now);
        phase_ = TeleopPhase::kDeliver;
      }
      break;
    }
    case TeleopPhase::kDeliver: {
      const int hand = receiving_hand(carrying_);
      if (react(hand_gripping(o, hand), now)) {
        plan({{command_, 1.0, 0.4, false},
              {command_ + Eigen::Vector3d(0.0, -0.05, 0.05), 1.0, 0.0, true},
              {layout_.robot_home, 1.0, 0.0, true}},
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
      const Eigen::Vector3d item = o.objects[static_cast<std::size_t>(receiving_)].position;
      if (!holding(o, receiving_)) {
        // not in the gripper: open and go for it again where it is now
        std::vector<Waypoint> retry = {{command_, 1.0, 0.3, false}};
        for (const Waypoint& w : receive_waypoints(item)) retry.push_back(w);
        plan(std::move(retry), now);
        break;
      }
      const bool released = (o.hands[1].position - item).norm() > 0.09 || !handing_back(o, 1);
      if (released) {
        const Eigen::Vector2d home = homes_[static_cast<std::size_t>(receiving_)];
        std::vector<Waypoint> back = {
            {command_ + Eigen::Vector3d(0.0, -0.05, 0.06), 0.0, 0.0, true}};
        for (const Waypoint& w : place_waypoints(
                 {home.x(), home.y(), half_heights_[static_cast<std::size_t>(receiving_)]})) {
          back.push_back(w);
        }
        back.push_back({layout_.robot_home, 1.0, 0.0, true});
        plan(std::move(back), now);
        phase_ = TeleopPhase::kReturn;
      }
      break;
    }
    case TeleopPhase::kReturn:
      --returns_left_;
      receiving_ = -1;
      phase_ = returns_left_ > 0 ? TeleopPhase::kHome : TeleopPhase::kDone;
      break;
    case TeleopPhase::kPlace:
    case TeleopPhase::kDone:
      break;
  }
}

}  // namespace tandem::sim
