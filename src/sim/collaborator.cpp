#include "tandem/sim/collaborator.hpp"

#include <cmath>
#include <limits>
#include <numbers>

namespace tandem::sim {

namespace {

// palm down is the identity; palm up turns the hand over about its long (y) axis
const Eigen::Quaterniond kPalmDown = Eigen::Quaterniond::Identity();
const Eigen::Quaterniond kPalmUp(Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitY()));
const Eigen::Quaterniond kGrip =
    kPalmUp * Eigen::Quaterniond(Eigen::AngleAxisd(0.45, Eigen::Vector3d::UnitX()));
const Eigen::Quaterniond kSideways(Eigen::AngleAxisd(std::numbers::pi / 2,
                                                     Eigen::Vector3d::UnitY()));

constexpr double kWorkHeight = 0.06;
constexpr double kCaptureRadius = 0.07;  // an item this close to the open palm can be taken

}  // namespace

Eigen::Vector3d held_item_offset(HandSignal signal, const Eigen::Quaterniond& hand) {
  const double up = (hand * Eigen::Vector3d::UnitZ()).z();
  if (signal == HandSignal::kHandBack || std::abs(up) < 0.5) return {0.0, -0.02, 0.07};
  if (up < 0.0) return {0.0, -0.01, 0.026};  // on the open palm
  return {0.0, 0.0, -0.03};                  // under a palm-down hand
}

const char* to_string(CollaboratorPhase phase) {
  switch (phase) {
    case CollaboratorPhase::kRest:
      return "rest";
    case CollaboratorPhase::kWork:
      return "work";
    case CollaboratorPhase::kPause:
      return "pause";
    case CollaboratorPhase::kReach:
      return "reach";
    case CollaboratorPhase::kAwait:
      return "await";
    case CollaboratorPhase::kTake:
      return "take";
    case CollaboratorPhase::kRetract:
      return "retract";
    case CollaboratorPhase::kPutDown:
      return "put-down";
    case CollaboratorPhase::kPickUp:
      return "pick-up";
    case CollaboratorPhase::kOffer:
      return "offer";
    case CollaboratorPhase::kAwaitGrasp:
      return "await-grasp";
    case CollaboratorPhase::kRelease:
      return "release";
    case CollaboratorPhase::kDone:
      return "done";
    case CollaboratorPhase::kAwaitRobot:
      return "await-robot";
  }
  return "unknown";
}

Collaborator::Collaborator(CollaboratorProfile profile, std::vector<ScriptStep> script,
                           const Eigen::Vector3d rest[2], const Eigen::Vector3d& zone)
    : profile_(std::move(profile)), script_(std::move(script)), zone_(zone) {
  rest_[0] = rest[0];
  rest_[1] = rest[1];
}

double Collaborator::draw(const Range& range, std::vector<double>& log) {
  const double v = draw_uniform(range, rng_);
  log.push_back(v);
  return v;
}

Eigen::Vector3d Collaborator::handover_point(int hand) const {
  return {zone_.x() + profile_.handover_offset + (hand == 0 ? -0.035 : 0.035), reach_,
          hand_height_};
}

Eigen::Vector3d Collaborator::sway(int hand, double time) const {
  const double a = working_ ? 3.0 * profile_.sway : profile_.sway;
  const double p = sway_phase_[hand];
  return {a * std::sin(1.3 * time + p), 0.6 * a * std::sin(0.9 * time + 2.0 * p),
          0.4 * a * std::sin(1.7 * time + 3.0 * p)};
}

Eigen::Vector3d Collaborator::work_position(int hand) const {
  return work_place_ + Eigen::Vector3d(hand == 0 ? -0.05 : 0.05, 0.0, kWorkHeight);
}

void Collaborator::reset(std::uint64_t seed, const int initially_held[2]) {
  rng_ = Rng(seed);
  timing_ = {};
  for (double& p : sway_phase_) p = 2.0 * std::numbers::pi * rng_.uniform();
  // the same person is not the same every time: +-1.5 cm of height and reach, +-15 % speed
  hand_height_ = profile_.hand_height + 0.015 * (2.0 * rng_.uniform() - 1.0);
  reach_ = profile_.reach + 0.015 * (2.0 * rng_.uniform() - 1.0);
  speed_ = profile_.speed * (1.0 + 0.15 * (2.0 * rng_.uniform() - 1.0));
  for (int h = 0; h < 2; ++h) {
    hands_.position[h] = rest_[h];
    hands_.orientation[h] = kPalmDown;
    hands_.holding[h] = initially_held[h];
    hands_.signal[h] = HandSignal::kNone;
    motion_[h] = {rest_[h], rest_[h], 0.0, 0.0};
  }
  working_ = false;
  work_place_ = rest_[1];
  wait_time_ = 0.0;
  last_time_ = 0.0;
  step_ = 0;
  phase_ = CollaboratorPhase::kRest;
  next_step(0.0);
}

void Collaborator::enter(CollaboratorPhase phase, double time) {
  phase_ = phase;
  phase_start_ = time;
}

void Collaborator::move_hand(int hand, const Eigen::Vector3d& to, double time) {
  const Eigen::Vector3d from = motion_[hand].at(time);
  motion_[hand] = {from, to, time, move_duration((to - from).norm(), speed_, 0.4)};
}

void Collaborator::put_down(int hand, const Eigen::Vector3d& rest, double time) {
  // release the item 5 mm above where it should rest
  move_hand(hand,
            rest + Eigen::Vector3d(0.0, 0.0, 0.005) -
                held_item_offset(hands_.signal[hand], hands_.orientation[hand]),
            time);
  enter(CollaboratorPhase::kPutDown, time);
}

void Collaborator::next_step(double time) {
  if (step_ >= script_.size()) {
    working_ = false;
    for (int h = 0; h < 2; ++h) move_hand(h, rest_[h], time);
    enter(CollaboratorPhase::kDone, time);
    return;
  }
  const ScriptStep& s = script_[step_];
  switch (s.kind) {
    case ScriptStep::Kind::kWork:
      working_ = true;
      work_place_ = s.place;
      for (int h = 0; h < 2; ++h) move_hand(h, work_position(h), time);
      phase_duration_ = draw(profile_.work, timing_.work);
      enter(CollaboratorPhase::kWork, time);
      break;
    case ScriptStep::Kind::kRequest:
    case ScriptStep::Kind::kHandBack:
    case ScriptStep::Kind::kPlace:
      // keeps working: nothing visible says how long this lasts
      phase_duration_ = draw(profile_.pause, timing_.pause);
      enter(CollaboratorPhase::kPause, time);
      break;
    case ScriptStep::Kind::kPutDown:
      put_down(s.hand, s.place, time);
      break;
    case ScriptStep::Kind::kAwaitRobot:
      // hands back on the table: visibly waiting for the robot
      working_ = false;
      for (int h = 0; h < 2; ++h) move_hand(h, rest_[h], time);
      enter(CollaboratorPhase::kAwaitRobot, time);
      break;
    case ScriptStep::Kind::kRest:
      working_ = false;
      for (int h = 0; h < 2; ++h) move_hand(h, rest_[h], time);
      enter(CollaboratorPhase::kRest, time);
      break;
    case ScriptStep::Kind::kKeepWorking:
      // the trial starts mid-task: no walk over from the rest pose
      working_ = true;
      work_place_ = s.place;
      for (int h = 0; h < 2; ++h) {
        const Eigen::Vector3d at = work_position(h);
        motion_[h] = {at, at, time, 0.0};
      }
      phase_duration_ = std::numeric_limits<double>::infinity();
      enter(CollaboratorPhase::kWork, time);
      break;
  }
}

const HandsState& Collaborator::update(const PersonView& view) {
  const double t = view.time;
  const double dt = t - last_time_;
  last_time_ = t;
  const bool have_step = step_ < script_.size();
  const ScriptStep* s = have_step ? &script_[step_] : nullptr;
  const auto finish_step = [&] {
    ++step_;
    next_step(t);
  };
  const auto retract = [&](int hand) {
    move_hand(hand, working_ ? work_position(hand) : rest_[hand], t);
    enter(CollaboratorPhase::kRetract, t);
  };

  switch (phase_) {
    case CollaboratorPhase::kWork:
      if (t - phase_start_ >= phase_duration_) finish_step();
      break;
    case CollaboratorPhase::kPause:
      if (t - phase_start_ >= phase_duration_) {
        if (s->kind == ScriptStep::Kind::kRequest) {
          move_hand(s->hand, handover_point(s->hand), t);
          hands_.orientation[s->hand] = kPalmUp;
          enter(CollaboratorPhase::kReach, t);
        } else if (hands_.holding[s->hand] == s->object) {
          // already in hand: hold it out straight away
          hands_.orientation[s->hand] = kSideways;
          move_hand(s->hand, handover_point(s->hand), t);
          enter(CollaboratorPhase::kOffer, t);
        } else {
          // reach for the item from above, palm down
          const int object = s->object;
          hands_.orientation[s->hand] = kPalmDown;
          move_hand(s->hand,
                    view.object_positions[static_cast<std::size_t>(object)] -
                        held_item_offset(HandSignal::kNone, kPalmDown),
                    t);
          enter(CollaboratorPhase::kPickUp, t);
        }
      }
      break;
    case CollaboratorPhase::kReach:
      if (motion_[s->hand].done(t)) enter(CollaboratorPhase::kAwait, t);
      break;
    case CollaboratorPhase::kAwait: {
      const Eigen::Vector3d palm = hands_.position[s->hand];
      if (view.robot_holding == s->object &&
          (view.object_positions[static_cast<std::size_t>(s->object)] - palm).norm() <
              kCaptureRadius) {
        phase_duration_ = draw(profile_.reaction, timing_.reaction);
        enter(CollaboratorPhase::kTake, t);
      }
      break;
    }
    case CollaboratorPhase::kTake:
      if (t - phase_start_ >= phase_duration_) {
        hands_.holding[s->hand] = s->object;
        hands_.orientation[s->hand] = kGrip;
      }
      break;
    case CollaboratorPhase::kPickUp:
      if (motion_[s->hand].done(t)) {
        hands_.holding[s->hand] = s->object;
        if (s->kind == ScriptStep::Kind::kPlace) {
          put_down(s->hand, s->place, t);
        } else {
          hands_.orientation[s->hand] = kSideways;
          move_hand(s->hand, handover_point(s->hand), t);
          enter(CollaboratorPhase::kOffer, t);
        }
      }
      break;
    case CollaboratorPhase::kAwaitRobot:
      if (view.robot_steps_done >= s->robot_steps) finish_step();
      break;
    case CollaboratorPhase::kOffer:
      if (motion_[s->hand].done(t)) enter(CollaboratorPhase::kAwaitGrasp, t);
      break;
    case CollaboratorPhase::kAwaitGrasp:
      if (view.robot_holding == s->object) {
        phase_duration_ = draw(profile_.reaction, timing_.reaction);
        enter(CollaboratorPhase::kRelease, t);
      }
      break;
    case CollaboratorPhase::kRelease:
      if (t - phase_start_ >= phase_duration_) {
        hands_.holding[s->hand] = -1;
        hands_.orientation[s->hand] = kPalmDown;
        retract(s->hand);
      }
      break;
    case CollaboratorPhase::kPutDown:
      if (motion_[s->hand].done(t)) {
        hands_.holding[s->hand] = -1;
        hands_.orientation[s->hand] = kPalmDown;
        retract(s->hand);
      }
      break;
    case CollaboratorPhase::kRetract:
      if (motion_[0].done(t) && motion_[1].done(t)) finish_step();
      break;
    case CollaboratorPhase::kRest:
    case CollaboratorPhase::kDone:
      break;
  }
  // a hand that has taken the item retracts once the robot has let go
  if (phase_ == CollaboratorPhase::kTake && hands_.holding[s->hand] == s->object &&
      view.robot_holding != s->object) {
    retract(s->hand);
  }

  const bool waiting_for_robot =
      phase_ == CollaboratorPhase::kAwait || phase_ == CollaboratorPhase::kTake ||
      phase_ == CollaboratorPhase::kAwaitGrasp || phase_ == CollaboratorPhase::kAwaitRobot;
  if (waiting_for_robot) wait_time_ += dt;
  for (int h = 0; h < 2; ++h) {
    hands_.signal[h] = HandSignal::kNone;
    hands_.position[h] = motion_[h].at(t);
    const bool still = motion_[h].done(t);
    // only a hand at rest sways: reaching and offering stay on their straight line
    if (still && !(have_step && waiting_for_robot && s->hand == h))
      hands_.position[h] += sway(h, t);
  }
  if (have_step && (phase_ == CollaboratorPhase::kAwait || phase_ == CollaboratorPhase::kTake)) {
    hands_.signal[s->hand] = HandSignal::kReady;
  }
  if (have_step &&
      (phase_ == CollaboratorPhase::kAwaitGrasp || phase_ == CollaboratorPhase::kRelease)) {
    hands_.signal[s->hand] = HandSignal::kHandBack;
  }
  return hands_;
}

}  // namespace tandem::sim
