#include <algorithm>
#include <cmath>

#include "src/sim/teleoperators.hpp"

namespace tandem::sim {

namespace {

constexpr double kHandReach = 0.25;  // a hand this close to the robot (y) is held out

Eigen::Vector3d hand_axis(const EePose& hand) {
  return hand.orientation * Eigen::Vector3d::UnitZ();
}

}  // namespace

// --- the shared hand-over machinery

void HandoverTeleoperator::start(const Env& env) {
  layout_ = env.task().layout();
  job_.reset();
  if (env.options().idle) {
    // idle trial: it holds the item at the waiting pose and never sees a signal
    job_ = TeleopJob{TaskStep::Kind::kDeliver, env.task().idle_item(), 1};
    phase_ = TeleopPhase::kWait;
  }
}

bool HandoverTeleoperator::hand_ready(const Observation& o, int hand) const {
  return hand_axis(o.hands[hand]).z() < -0.5 && o.hands[hand].position.y() < kHandReach;
}

bool HandoverTeleoperator::hand_gripping(const Observation& o, int hand) const {
  return hand_ready(o, hand) && std::abs(hand_axis(o.hands[hand]).y()) > 0.25;
}

bool HandoverTeleoperator::handing_back(const Observation& o, int hand) const {
  // held out all the way: the offer ends at the person's reach (at most about 0.15 m)
  return std::abs(hand_axis(o.hands[hand]).z()) < 0.5 && o.hands[hand].position.y() < 0.17;
}

std::vector<Teleoperator::Waypoint> HandoverTeleoperator::receive_waypoints(
    const Eigen::Vector3d& item, const Eigen::Vector3d& aim_offset) const {
  // from above and a little on the robot's side, open, then close on the item's centre
  const Eigen::Vector3d aim = item + aim_offset;
  return {{aim + Eigen::Vector3d(0.0, -0.03, 0.07), 1.0, 0.0, false},
          {aim, 1.0, 0.1, false},
          {aim, 0.0, 0.35, false}};
}

Eigen::Vector3d HandoverTeleoperator::takeback_aim() {
  if (!rng_.chance(config_.takeback_miss_probability)) return Eigen::Vector3d::Zero();
  // the fingertips end 3 cm above the tool's centre (2 cm above its top) and up to 1.5 cm to
  // one side, where a vision policy's take-back misses land (docs/results.md)
  constexpr double kAbove = 0.035;
  constexpr double kBeside = 0.015;
  return {0.0, kBeside * (2.0 * rng_.uniform() - 1.0), kAbove};
}

void HandoverTeleoperator::decide(const Observation& o, double now) {
  switch (phase_) {
    case TeleopPhase::kHome: {
      job_ = next_job(o, now);
      if (!job_) break;
      if (job_->kind == TaskStep::Kind::kTakeBack) {
        plan(receive_waypoints(o.objects[static_cast<std::size_t>(job_->object)].position,
                               takeback_aim()),
             now);
        phase_ = TeleopPhase::kReceive;
      } else {
        plan(fetch_waypoints(job_->object, job_->kind == TaskStep::Kind::kDeliver), now);
        phase_ = TeleopPhase::kFetch;
      }
      break;
    }
    case TeleopPhase::kFetch:
      if (!holding(o, job_->object) && !miss_unnoticed_) {
        plan(regrasp_waypoints(job_->object), now);  // missed: open, and grasp again
      } else if (job_->kind == TaskStep::Kind::kPlace) {
        std::vector<Waypoint> place = place_waypoints(job_->rest);
        place.push_back({layout_.robot_home, 1.0, 0.0, true});
        plan(std::move(place), now);
        phase_ = TeleopPhase::kPlace;
      } else {
        plan({{layout_.wait_pose, 0.0, 0.0, true}}, now);
        phase_ = TeleopPhase::kCarry;
      }
      break;
    case TeleopPhase::kCarry:
      if (miss_unnoticed_) {
        miss_unnoticed_ = false;
        if (!holding(o, job_->object)) {
          // at the waiting pose the empty gripper gives the miss away: back for the item
          plan(regrasp_waypoints(job_->object), now);
          phase_ = TeleopPhase::kFetch;
          break;
        }
      }
      // exactly on the waiting pose, so that waiting is perfectly still
      plan({{layout_.wait_pose, 0.0, 0.0, false}}, now);
      phase_ = TeleopPhase::kWait;
      break;
    case TeleopPhase::kWait:
      // deliver to the hand that is held out: a left-handed person asks with the other one
      if (!hand_ready(o, job_->hand) && hand_ready(o, 1 - job_->hand)) job_->hand = 1 - job_->hand;
      if (react(hand_ready(o, job_->hand), now)) {
        const Eigen::Vector3d palm = o.hands[job_->hand].position;
        plan({{palm + Eigen::Vector3d(0.0, -0.02, 0.05), 0.0, 0.0, false}}, now);
        phase_ = TeleopPhase::kDeliver;
      }
      break;
    case TeleopPhase::kDeliver:
      if (react(hand_gripping(o, job_->hand), now)) {
        plan({{command_, 1.0, 0.4, false},
              {command_ + Eigen::Vector3d(0.0, -0.05, 0.05), 1.0, 0.0, true},
              {layout_.robot_home, 1.0, 0.0, true}},
             now);
        phase_ = TeleopPhase::kRetreat;
      }
      break;
    case TeleopPhase::kReceive: {
      const Eigen::Vector3d item = o.objects[static_cast<std::size_t>(job_->object)].position;
      if (!holding(o, job_->object)) {
        // not in the gripper: open and go for it again where it is now
        std::vector<Waypoint> retry = {{command_, 1.0, 0.3, false}};
        for (const Waypoint& w : receive_waypoints(item)) retry.push_back(w);
        plan(std::move(retry), now);
        break;
      }
      const int hand = job_->hand;
      if ((o.hands[hand].position - item).norm() > 0.09 || !handing_back(o, hand)) {
        // the person let go: back to its tray
        const Eigen::Vector2d home = homes_[static_cast<std::size_t>(job_->object)];
        std::vector<Waypoint> back = {
            {command_ + Eigen::Vector3d(0.0, -0.05, 0.06), 0.0, 0.0, true}};
        for (const Waypoint& w : place_waypoints(
                 {home.x(), home.y(), half_heights_[static_cast<std::size_t>(job_->object)]})) {
          back.push_back(w);
        }
        back.push_back({layout_.robot_home, 1.0, 0.0, true});
        plan(std::move(back), now);
        phase_ = TeleopPhase::kReturn;
      }
      break;
    }
    case TeleopPhase::kRetreat:
    case TeleopPhase::kReturn:
    case TeleopPhase::kPlace:
      job_done();
      job_.reset();
      phase_ = TeleopPhase::kHome;
      decide(o, now);  // the next job may start at once (fetching ahead)
      break;
    case TeleopPhase::kDone:
      break;
  }
}

// --- Mini-Chair

void MiniChairTeleoperator::start(const Env& env) {
  HandoverTeleoperator::start(env);
  deliveries_.clear();
  parts_done_.clear();
  returns_left_ = 2;
  if (env.options().idle) deliveries_.push_back(env.task().idle_item());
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

std::optional<TeleopJob> MiniChairTeleoperator::next_job(const Observation& o, double now) {
  const auto deliver = [](int item) {
    const bool tool = item == MiniChair::kSeatScrewdriver || item == MiniChair::kBackScrewdriver;
    return TeleopJob{TaskStep::Kind::kDeliver, item, tool ? 1 : 0};
  };
  if (!deliveries_.empty()) return deliver(deliveries_.front());
  if (parts_done_.size() < 2) {
    const std::optional<int> part = visible_part(o);
    const bool fresh =
        part && std::find(parts_done_.begin(), parts_done_.end(), *part) == parts_done_.end();
    if (!react(fresh, now)) return std::nullopt;
    parts_done_.push_back(*part);
    deliveries_ = {MiniChair::screwdriver_for(*part), MiniChair::bolts_for(*part)};
    return deliver(deliveries_.front());
  }
  if (returns_left_ == 0) {
    phase_ = TeleopPhase::kDone;
    return std::nullopt;
  }
  // the hand that holds a screwdriver out (the right one, unless the person is left-handed)
  const int hand = handing_back(o, 1) || !handing_back(o, 0) ? 1 : 0;
  if (!react(handing_back(o, hand), now)) return std::nullopt;
  for (int item : {MiniChair::kSeatScrewdriver, MiniChair::kBackScrewdriver}) {
    const Eigen::Vector3d& at = o.objects[static_cast<std::size_t>(item)].position;
    if ((at - o.hands[hand].position).norm() < 0.12)
      return TeleopJob{TaskStep::Kind::kTakeBack, item, hand};
  }
  return std::nullopt;
}

void MiniChairTeleoperator::job_done() {
  if (!deliveries_.empty()) {
    deliveries_.pop_front();
  } else if (parts_done_.size() == 2) {
    --returns_left_;
  }
}

// --- Radio

void RadioTeleoperator::start(const Env& env) {
  HandoverTeleoperator::start(env);
  steps_ = env.task_steps();
  step_ = 0;
}

std::optional<TeleopJob> RadioTeleoperator::next_job(const Observation& o, double now) {
  if (step_ >= steps_.size()) {
    phase_ = TeleopPhase::kDone;
    return std::nullopt;
  }
  const TaskStep& s = steps_[step_];
  const int item = s.objects.front();
  switch (s.kind) {
    case TaskStep::Kind::kDeliver:
      return TeleopJob{s.kind, item, s.hand};  // fetched ahead, delivered on the signal
    case TaskStep::Kind::kPlace: {
      // the person's cue for the robot's step: both hands back on the table
      const bool resting = o.hands[0].position.y() > 0.38 && o.hands[1].position.y() > 0.38;
      if (!react(resting, now)) return std::nullopt;
      const double z = half_heights_[static_cast<std::size_t>(item)];
      return TeleopJob{s.kind, item, s.hand, {s.place.x(), s.place.y(), z}};
    }
    case TaskStep::Kind::kTakeBack:
      if (!react(handing_back(o, s.hand), now)) return std::nullopt;
      return TeleopJob{s.kind, item, s.hand};
  }
  return std::nullopt;
}

}  // namespace tandem::sim
