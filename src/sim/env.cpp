#include "tandem/sim/env.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem::sim {

namespace {

constexpr double kZoneRadius = 0.12;  // a release this close to a hand-over point is a hand-over
constexpr double kHomeTolerance = 0.035;  // an item this close to its tray spot is back home
constexpr double kFalseStartDistance = 0.05;
constexpr double kStuckAfter = 90.0;  // s without progress
constexpr double kIdleTrialLength = 300.0;

}  // namespace

void EnvOptions::validate() const {
  const std::unique_ptr<Task> t = make_task(task);  // throws for an unknown task
  if (idle && t->idle_item() < 0) {
    throw ConfigError(fmt::format("task '{}' has no idle trial (mini-chair has)", task));
  }
  if (!(control_hz >= 1.0 && control_hz <= 200.0)) {
    throw ConfigError(fmt::format("env.control_hz must be in 1..200 Hz, got {}", control_hz));
  }
  if (!(time_limit >= 0.0) || !std::isfinite(time_limit)) {
    throw ConfigError(
        fmt::format("env.time_limit must be >= 0 s (0: the task's), got {}", time_limit));
  }
  if (image_width < 1 || image_height < 1 || image_width > 4096 || image_height > 4096) {
    throw ConfigError(fmt::format("env.image_size must be 1..4096 pixels, got {} x {}", image_width,
                                  image_height));
  }
}

Env::Env(const EnvOptions& options)
    : options_((options.validate(), options)),
      task_(make_task(options.task)),
      scene_(task_->scene(options.image_width, options.image_height)),
      tracker_(options.arm) {
  data_ = mj_makeData(scene_.model());
  substeps_ = std::max(
      1, static_cast<int>(std::lround(1.0 / (options_.control_hz * scene_.model()->opt.timestep))));
  free_.resize(scene_.spec().objects.size());
}

Env::~Env() {
  if (snapshot_data_) mj_deleteData(snapshot_data_);
  mj_deleteData(data_);
}

double Env::time_limit() const {
  if (options_.time_limit > 0.0) return options_.time_limit;
  return options_.idle ? kIdleTrialLength : task_->time_limit();
}

Eigen::Vector3d Env::tcp() const {
  return Eigen::Map<const Eigen::Vector3d>(data_->site_xpos + 3 * scene_.tcp_site);
}

std::string Env::object_name(int object) const {
  return object < 0 ? "" : scene_.spec().objects[static_cast<std::size_t>(object)].name;
}

void Env::add(std::vector<Event>& events, EventKind kind, Severity severity, int object,
              std::string detail) {
  events.push_back({time_, kind, severity, object_name(object), std::move(detail)});
  // a hand-over is the step that moves an item between robot and person; a missed grasp is
  // manipulation whatever the step
  const bool handover_step = options_.idle || (next_step_ < steps_.size() &&
                                               steps_[next_step_].kind != TaskStep::Kind::kPlace);
  const bool handover =
      kind == EventKind::kHandoverCollision || (kind != EventKind::kGraspMiss && handover_step);
  if (severity == Severity::kMistake) {
    ++stats_.mistakes;
    if (handover) ++stats_.handover_mistakes;
  }
  if (severity == Severity::kFailure) {
    ++stats_.failures;
    if (handover) ++stats_.handover_failures;
  }
  if (kind == EventKind::kFalseStart) ++stats_.false_starts;
  if (kind == EventKind::kFalseCommitment) ++stats_.false_commitments;
  if (kind == EventKind::kWrongCommitment) ++stats_.wrong_commitments;
  if (kind == EventKind::kHandoverCollision) ++stats_.handover_collisions;
}

void Env::place_gripper(const Eigen::Vector3d& tcp_position, double opening) {
  const mjModel* m = scene_.model();
  const Eigen::Vector3d body =
      tcp_position + Eigen::Vector3d(0.0, 0.0, GripperGeometry::kTcpOffset);
  const int qadr = m->jnt_qposadr[m->body_jntadr[scene_.gripper_body]];
  const int vadr = m->jnt_dofadr[m->body_jntadr[scene_.gripper_body]];
  for (int i = 0; i < 3; ++i) {
    data_->qpos[qadr + i] = body[i];
    data_->mocap_pos[3 * scene_.gripper_mocap + i] = body[i];
  }
  const double identity[4] = {1.0, 0.0, 0.0, 0.0};
  for (int i = 0; i < 4; ++i) {
    data_->qpos[qadr + 3 + i] = identity[i];
    data_->mocap_quat[4 * scene_.gripper_mocap + i] = identity[i];
  }
  for (int i = 0; i < 6; ++i) data_->qvel[vadr + i] = 0.0;
  for (int f = 0; f < 2; ++f) {
    data_->qpos[scene_.finger_joint_qpos[f]] = opening * GripperGeometry::kFingerTravel;
    data_->ctrl[f] = opening * GripperGeometry::kFingerTravel;
  }
  tracker_.reset(body);
  target_ = tcp_position;
  gripper_command_ = opening;
}

void Env::reset_object(int object) {
  const ObjectSpec& spec = scene_.spec().objects[static_cast<std::size_t>(object)];
  const int q = scene_.object_qpos[static_cast<std::size_t>(object)];
  const int v = scene_.object_dof[static_cast<std::size_t>(object)];
  const double pose[7] = {spec.home.x(), spec.home.y(), spec.half_size.z() + 0.0005, 1, 0, 0, 0};
  for (int i = 0; i < 7; ++i) data_->qpos[q + i] = pose[i];
  for (int i = 0; i < 6; ++i) data_->qvel[v + i] = 0.0;
  free_[static_cast<std::size_t>(object)].reset();
}

Observation Env::reset(std::uint64_t seed, const ResetOptions& overrides) {
  if (overrides.idle.value_or(options_.idle) && task_->idle_item() < 0) {
    throw ConfigError(fmt::format("task '{}' has no idle trial (mini-chair has)", task_->name()));
  }
  if (overrides.profile) options_.profile = *overrides.profile;
  if (overrides.idle) options_.idle = *overrides.idle;
  mj_resetData(scene_.model(), data_);
  Rng rng(seed);
  EpisodePlan plan = task_->plan(rng);
  const TaskLayout& layout = task_->layout();
  if (options_.idle) plan = {{}, task_->idle_script(), "idle"};
  if (options_.profile.left_handed) {
    // a left-handed person does with the left hand what the scripts give the right one
    for (TaskStep& step : plan.steps) step.hand = 1 - step.hand;
    for (ScriptStep& step : plan.script) step.hand = 1 - step.hand;
  }
  intent_ = plan.intent;
  steps_ = plan.steps;
  std::vector<ScriptStep> script = std::move(plan.script);
  collaborator_ = std::make_unique<Collaborator>(options_.profile, std::move(script),
                                                 layout.hand_rest, layout.zone);
  const int none[2] = {-1, -1};
  collaborator_->reset(seed ^ 0x9E3779B97F4A7C15ULL, none);

  time_ = 0.0;
  next_step_ = 0;
  robot_holding_ = -1;
  for (auto& f : free_) f.reset();
  closing_ = false;
  grasped_while_closed_ = false;
  object_near_at_close_ = false;
  hand_contact_[0] = hand_contact_[1] = false;
  last_signal_[0] = last_signal_[1] = HandSignal::kNone;
  false_start_armed_ = false;  // armed once the robot waits at the waiting pose
  last_progress_time_ = 0.0;
  stuck_reported_ = false;
  reset_due_ = -1.0;
  stats_ = {};
  stats_.steps_total = static_cast<int>(steps_.size());
  for (int o = 0; o < static_cast<int>(free_.size()); ++o) reset_object(o);
  if (options_.idle) {
    reset_to_waiting();
  } else {
    place_gripper(layout.robot_home, 1.0);
  }
  hands_ = collaborator_->update({0.0, robot_holding_, 0, {}});
  place_hands();
  follow_attachments();
  mj_forward(scene_.model(), data_);
  last_tcp_ = tcp();
  return observe();
}

void Env::reset_to_waiting() {
  // the robot holds the seat screwdriver at the pre-hand-over pose, fingers on it
  const int tool = task_->idle_item();
  const Eigen::Vector3d wait = task_->layout().wait_pose;
  const double width = scene_.spec().objects[tool].half_size.y();
  place_gripper(wait, std::max(0.0, (width - 0.002) / GripperGeometry::kFingerTravel));
  gripper_command_ = 0.0;
  closing_ = true;
  grasped_while_closed_ = true;
  const int q = scene_.object_qpos[tool];
  for (int i = 0; i < 3; ++i) data_->qpos[q + i] = wait[i];
  const double identity[4] = {1, 0, 0, 0};
  for (int i = 0; i < 4; ++i) data_->qpos[q + 3 + i] = identity[i];
  free_[tool].reset();
  mj_forward(scene_.model(), data_);
  attach_to_robot(tool);
}

void Env::place_hands() {
  for (int h = 0; h < 2; ++h) {
    const int id = scene_.hand_mocap[h];
    for (int i = 0; i < 3; ++i) data_->mocap_pos[3 * id + i] = hands_.position[h][i];
    data_->mocap_quat[4 * id] = hands_.orientation[h].w();
    data_->mocap_quat[4 * id + 1] = hands_.orientation[h].x();
    data_->mocap_quat[4 * id + 2] = hands_.orientation[h].y();
    data_->mocap_quat[4 * id + 3] = hands_.orientation[h].z();
  }
}

void Env::attach_to_robot(int object) {
  const int g = scene_.gripper_body;
  const int b = scene_.object_body[static_cast<std::size_t>(object)];
  const Eigen::Vector3d pg = Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * g);
  const Eigen::Quaterniond qg(data_->xquat[4 * g], data_->xquat[4 * g + 1], data_->xquat[4 * g + 2],
                              data_->xquat[4 * g + 3]);
  const Eigen::Vector3d po = Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * b);
  const Eigen::Quaterniond qo(data_->xquat[4 * b], data_->xquat[4 * b + 1], data_->xquat[4 * b + 2],
                              data_->xquat[4 * b + 3]);
  for (int f = 0; f < 2; ++f) grip_q_[f] = data_->qpos[scene_.finger_joint_qpos[f]];
  robot_rel_pos_ = qg.conjugate() * (po - pg);
  robot_rel_quat_ = qg.conjugate() * qo;
  robot_holding_ = object;
  free_[static_cast<std::size_t>(object)].reset();
}

void Env::follow_attachments() {
  const auto set_pose = [&](int object, const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
    const int qa = scene_.object_qpos[static_cast<std::size_t>(object)];
    const int va = scene_.object_dof[static_cast<std::size_t>(object)];
    for (int i = 0; i < 3; ++i) data_->qpos[qa + i] = p[i];
    data_->qpos[qa + 3] = q.w();
    data_->qpos[qa + 4] = q.x();
    data_->qpos[qa + 5] = q.y();
    data_->qpos[qa + 6] = q.z();
    for (int i = 0; i < 6; ++i) data_->qvel[va + i] = 0.0;
  };
  for (int h = 0; h < 2; ++h) {
    const int held = hands_.holding[h];
    if (held >= 0 && held != robot_holding_) {
      set_pose(held, hands_.position[h] + held_item_offset(hands_.signal[h], hands_.orientation[h]),
               Eigen::Quaterniond::Identity());
    }
  }
  if (robot_holding_ >= 0) {
    // the gripper's pose from qpos (the free joint), current within this substep
    const mjModel* m = scene_.model();
    const int qadr = m->jnt_qposadr[m->body_jntadr[scene_.gripper_body]];
    const Eigen::Vector3d pg(data_->qpos[qadr], data_->qpos[qadr + 1], data_->qpos[qadr + 2]);
    const Eigen::Quaterniond qg(data_->qpos[qadr + 3], data_->qpos[qadr + 4], data_->qpos[qadr + 5],
                                data_->qpos[qadr + 6]);
    set_pose(robot_holding_, pg + qg * robot_rel_pos_, qg * robot_rel_quat_);
  }
}

void Env::scan_contacts(std::vector<Event>& events) {
  std::vector<int> touches(scene_.spec().objects.size(), 0);  // bit 0: left finger, bit 1: right
  bool hand_touch[2] = {false, false};
  for (int c = 0; c < data_->ncon; ++c) {
    const mjContact& con = data_->contact[c];
    if (con.dist > 0.001) continue;
    const int geoms[2] = {con.geom1, con.geom2};
    for (int side = 0; side < 2; ++side) {
      const int a = geoms[side];
      const int b = geoms[1 - side];
      for (int f = 0; f < 2; ++f) {
        if (a != scene_.finger_geoms[f]) continue;
        for (std::size_t o = 0; o < touches.size(); ++o) {
          if (b == scene_.object_geom[o]) touches[o] |= 1 << f;
        }
      }
      if (scene_.is_robot_geom[static_cast<std::size_t>(a)]) {
        const int h = scene_.geom_hand[static_cast<std::size_t>(b)];
        if (h >= 0) hand_touch[h] = true;
      }
    }
  }
  // grasp assist: engages only while the gripper is commanded closed and both fingers touch
  if (robot_holding_ < 0 && closing_) {
    for (std::size_t o = 0; o < touches.size(); ++o) {
      if (touches[o] != 3) continue;
      attach_to_robot(static_cast<int>(o));
      grasped_while_closed_ = true;
      if (next_step_ < steps_.size() && !steps_[next_step_].accepts(static_cast<int>(o))) {
        add(events, EventKind::kWrongCommitment, Severity::kMistake, static_cast<int>(o),
            fmt::format("picked {} while the next step needs {}", object_name(static_cast<int>(o)),
                        object_name(steps_[next_step_].objects.front())));
      }
      break;
    }
  }
  for (int h = 0; h < 2; ++h) {
    const bool in_handover = hands_.signal[h] != HandSignal::kNone;
    if (hand_touch[h] && in_handover && !hand_contact_[h]) {
      add(events, EventKind::kHandoverCollision, Severity::kInfo, robot_holding_,
          fmt::format("robot touched the {} hand", h == 0 ? "left" : "right"));
    }
    hand_contact_[h] = hand_touch[h] && in_handover;
  }
}

void Env::release_from_robot(std::vector<Event>& events) {
  const int object = robot_holding_;
  robot_holding_ = -1;
  for (int h = 0; h < 2; ++h) {
    if (hands_.holding[h] == object) {
      add(events, EventKind::kHandover, Severity::kInfo, object,
          fmt::format("robot to {} hand", h == 0 ? "left" : "right"));
      return;
    }
  }
  free_[static_cast<std::size_t>(object)] = Release{time_, true, -1.0};
  const Eigen::Vector3d p = tcp();
  bool near_zone = false;
  for (int h = 0; h < 2; ++h) {
    const Eigen::Vector3d point = collaborator_->handover_point(h);
    if ((p.head<2>() - point.head<2>()).norm() < kZoneRadius && p.z() < point.z() + 0.12) {
      near_zone = true;
    }
  }
  const bool signalled =
      hands_.signal[0] == HandSignal::kReady || hands_.signal[1] == HandSignal::kReady;
  // a hand-over is only due when the next step is one; the zone means nothing otherwise
  const bool handover_task = options_.idle || (next_step_ < steps_.size() &&
                                               steps_[next_step_].kind == TaskStep::Kind::kDeliver);
  if (handover_task && near_zone && !signalled) {
    add(events, EventKind::kFalseCommitment, Severity::kFailure, object,
        "released in the hand-over zone with no hand out");
    if (options_.idle) reset_due_ = time_ + 1.0;
  }
}

void Env::settle_free_objects(std::vector<Event>& events) {
  for (std::size_t o = 0; o < free_.size(); ++o) {
    if (!free_[o]) continue;
    const int object = static_cast<int>(o);
    const int b = scene_.object_body[o];
    const Eigen::Vector3d p = Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * b);
    const int v = scene_.object_dof[o];
    const double speed = Eigen::Map<const Eigen::Vector3d>(data_->qvel + v).norm();
    if (p.z() < -0.05) {
      add(events, EventKind::kDrop, Severity::kFailure, object, "fell off the table");
      reset_object(object);
      add(events, EventKind::kReset, Severity::kInfo, object, "experimenter put it back");
      continue;
    }
    Release& r = *free_[o];
    if (speed > 0.01) {
      r.still_since = -1.0;
      continue;
    }
    if (r.still_since < 0.0) r.still_since = time_;
    if (time_ - r.still_since < 0.3) continue;
    const ObjectSpec& spec = scene_.spec().objects[o];
    const bool home = (p.head<2>() - spec.home).norm() < kHomeTolerance;
    free_[o].reset();
    const TaskStep* next = next_step_ < steps_.size() ? &steps_[next_step_] : nullptr;
    if (next && next->kind == TaskStep::Kind::kPlace &&
        (p.head<2>() - next->place).norm() < kHomeTolerance) {
      if (r.by_robot && collaborator_->phase() != CollaboratorPhase::kAwaitRobot) {
        // the person has not shown what comes next: placing now is a guess
        add(events, EventKind::kFalseCommitment, Severity::kFailure, object,
            "placed before the person showed which block comes next");
        reset_object(object);
        add(events, EventKind::kReset, Severity::kInfo, object, "experimenter put it back");
      } else if (next->accepts(object)) {
        complete_step(events, object, "placed");
      } else if (r.by_robot) {
        add(events, EventKind::kWrongCommitment, Severity::kFailure, object,
            fmt::format("placed {} where {} belongs", object_name(object),
                        object_name(next->objects.front())));
        reset_object(object);
        add(events, EventKind::kReset, Severity::kInfo, object, "experimenter put it back");
      }
      continue;
    }
    if (home) {
      if (next && next->accepts(object) && next->kind == TaskStep::Kind::kTakeBack) {
        complete_step(events, object, "put back in its tray");
      }
    } else if (r.by_robot) {
      add(events, EventKind::kDrop, Severity::kFailure, object,
          fmt::format("left at [{:.3f}, {:.3f}, {:.3f}]", p.x(), p.y(), p.z()));
      if (!options_.idle) {
        reset_object(object);
        add(events, EventKind::kReset, Severity::kInfo, object, "experimenter put it back");
      }
    }
  }
}

void Env::complete_step(std::vector<Event>& events, int object, const char* how) {
  ++next_step_;
  ++stats_.steps_done;
  last_progress_time_ = time_;
  add(events, EventKind::kStepDone, Severity::kInfo, object, how);
}

void Env::update_steps(std::vector<Event>& events) {
  if (next_step_ >= steps_.size()) return;
  const TaskStep& s = steps_[next_step_];
  const int held = hands_.holding[s.hand];
  if (s.kind == TaskStep::Kind::kDeliver && s.accepts(held) && robot_holding_ != held) {
    complete_step(events, held, "delivered");
    false_start_armed_ = false;
  }
}

void Env::label_false_start(std::vector<Event>& events) {
  // waiting context: the robot holds the item of the next delivery and the person has not asked;
  // leaving the waiting pose in any direction then is a start nobody asked for (SPEC §8)
  if (next_step_ >= steps_.size() && !options_.idle) return;
  const bool deliver_next = options_.idle || (steps_[next_step_].kind == TaskStep::Kind::kDeliver &&
                                              steps_[next_step_].accepts(robot_holding_));
  const bool signalled =
      hands_.signal[0] != HandSignal::kNone || hands_.signal[1] != HandSignal::kNone;
  if (!deliver_next || robot_holding_ < 0 || signalled) {
    if (signalled) false_start_armed_ = false;  // it asked: moving now is right
    return;
  }
  const double away = (tcp() - task_->layout().wait_pose).norm();
  if (false_start_armed_ && away > kFalseStartDistance) {
    add(events, EventKind::kFalseStart, Severity::kInfo, robot_holding_,
        fmt::format("left the waiting pose by {:.0f} cm before any signal",
                    100.0 * kFalseStartDistance));
    false_start_armed_ = false;
  }
  if (away < 0.5 * kFalseStartDistance) false_start_armed_ = true;
}

StepResult Env::step(const StateVector& action) {
  StepResult result;
  std::vector<Event>& events = result.events;
  if (action.allFinite()) {
    target_ = action.head<3>();
    gripper_command_ = std::clamp(action[kGripper], 0.0, 1.0);
  }
  const bool close_now = gripper_command_ < 0.5;
  if (close_now && !closing_) {
    // a new closure: remember whether it is aimed at an item, to spot a miss when it reopens
    closing_ = true;
    grasped_while_closed_ = robot_holding_ >= 0;
    object_near_at_close_ = false;
    const Eigen::Vector3d centre = tcp();
    for (std::size_t o = 0; o < free_.size(); ++o) {
      const Eigen::Vector3d p =
          Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * scene_.object_body[o]);
      if ((p - centre).norm() < 0.08) object_near_at_close_ = true;
    }
  }
  if (!close_now && closing_) {
    closing_ = false;
    if (robot_holding_ >= 0) {
      release_from_robot(events);
    } else if (!grasped_while_closed_ && object_near_at_close_) {
      add(events, EventKind::kGraspMiss, Severity::kMistake, -1,
          "closed next to an item, held nothing");
    }
  }

  const mjModel* m = scene_.model();
  const double dt = m->opt.timestep;
  const Eigen::Vector3d body_target =
      target_ + Eigen::Vector3d(0.0, 0.0, GripperGeometry::kTcpOffset);
  for (int k = 0; k < substeps_; ++k) {
    const Eigen::Vector3d mocap = tracker_.update(body_target, dt);
    for (int i = 0; i < 3; ++i) data_->mocap_pos[3 * scene_.gripper_mocap + i] = mocap[i];
    for (int f = 0; f < 2; ++f) {
      // holding an item, the fingers stop where they closed on it: squeezing a kinematically
      // held item only builds up penetration that would fling it on release
      const double wanted = gripper_command_ * GripperGeometry::kFingerTravel;
      data_->ctrl[f] = robot_holding_ >= 0 ? std::max(wanted, grip_q_[f] - 0.0005) : wanted;
    }
    PersonView view{time_ + dt, robot_holding_, stats_.steps_done, {}};
    for (int o : scene_.object_body) {
      view.object_positions.emplace_back(Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * o));
    }
    hands_ = collaborator_->update(view);
    place_hands();
    follow_attachments();
    mj_step(m, data_);
    time_ += dt;
    scan_contacts(events);
  }
  follow_attachments();
  // positions only: the observation and the renderer need poses, the next mj_step recomputes the
  // rest
  mj_kinematics(m, data_);

  for (int h = 0; h < 2; ++h) {
    if (hands_.signal[h] != HandSignal::kNone && last_signal_[h] == HandSignal::kNone) {
      add(events, EventKind::kSignal, Severity::kInfo, -1,
          fmt::format(
              "{} hand: {}", h == 0 ? "left" : "right",
              hands_.signal[h] == HandSignal::kReady ? "ready to receive" : "handing back"));
    }
    last_signal_[h] = hands_.signal[h];
  }
  settle_free_objects(events);
  update_steps(events);
  label_false_start(events);
  if (options_.idle && reset_due_ >= 0.0 && time_ >= reset_due_) {
    reset_due_ = -1.0;
    reset_to_waiting();
    add(events, EventKind::kReset, Severity::kInfo, task_->idle_item(),
        "idle trial: back to the waiting state");
  }

  const Eigen::Vector3d p = tcp();
  const double moved = (p - last_tcp_).norm();
  stats_.path_length += moved;
  if (moved / control_period() > 0.01) stats_.robot_active += control_period();
  last_tcp_ = p;
  stats_.duration = time_;
  stats_.human_wait = collaborator_->wait_time();
  stats_.progress = steps_.empty() ? 1.0 : static_cast<double>(stats_.steps_done) / steps_.size();

  if (!steps_.empty() && next_step_ >= steps_.size()) {
    stats_.success = true;
    add(events, EventKind::kTaskDone, Severity::kInfo, -1, "every step done");
    result.done = true;
  } else if (time_ >= time_limit() - 1e-9) {
    if (!steps_.empty()) add(events, EventKind::kTimeLimit, Severity::kInfo, -1, "time limit");
    result.done = true;
  }
  if (!steps_.empty() && !stuck_reported_ && time_ - last_progress_time_ > kStuckAfter) {
    add(events, EventKind::kStuck, Severity::kFailure, -1, "no progress for 90 s");
    stuck_reported_ = true;
  }
  result.observation = observe();
  return result;
}

Image Env::render(const std::string& camera) {
  if (!renderer_) renderer_ = std::make_unique<Renderer>(scene_);
  return renderer_->render(scene_, data_, camera);
}

namespace {

std::vector<double> copy_of(const mjtNum* values, int count) {
  return std::vector<double>(values, values + count);
}

void restore(const std::vector<double>& from, mjtNum* to, int count, const char* field) {
  if (from.size() != static_cast<std::size_t>(count)) {
    throw ConfigError(fmt::format(
        "render: the pose snapshot's {} has {} values, this scene needs {} (a snapshot of "
        "another task's Env?)",
        field, from.size(), count));
  }
  std::copy(from.begin(), from.end(), to);
}

}  // namespace

PoseSnapshot Env::pose_snapshot() const {
  const mjModel* m = scene_.model();
  return {copy_of(data_->qpos, m->nq),
          copy_of(data_->mocap_pos, 3 * m->nmocap),
          copy_of(data_->mocap_quat, 4 * m->nmocap),
          copy_of(data_->cam_xpos, 3 * m->ncam),
          copy_of(data_->cam_xmat, 9 * m->ncam),
          copy_of(data_->light_xpos, 3 * m->nlight),
          copy_of(data_->light_xdir, 3 * m->nlight)};
}

Image Env::render(const std::string& camera, const PoseSnapshot& snapshot) {
  const mjModel* m = scene_.model();
  if (!snapshot_data_) snapshot_data_ = mj_makeData(m);
  restore(snapshot.qpos, snapshot_data_->qpos, m->nq, "qpos");
  restore(snapshot.mocap_pos, snapshot_data_->mocap_pos, 3 * m->nmocap, "mocap_pos");
  restore(snapshot.mocap_quat, snapshot_data_->mocap_quat, 4 * m->nmocap, "mocap_quat");
  mj_kinematics(m, snapshot_data_);
  // the cameras and lights as step() left them: its mj_kinematics does not move them
  restore(snapshot.cam_xpos, snapshot_data_->cam_xpos, 3 * m->ncam, "cam_xpos");
  restore(snapshot.cam_xmat, snapshot_data_->cam_xmat, 9 * m->ncam, "cam_xmat");
  restore(snapshot.light_xpos, snapshot_data_->light_xpos, 3 * m->nlight, "light_xpos");
  restore(snapshot.light_xdir, snapshot_data_->light_xdir, 3 * m->nlight, "light_xdir");
  if (!renderer_) renderer_ = std::make_unique<Renderer>(scene_);
  return renderer_->render(scene_, snapshot_data_, camera);
}

Observation Env::observe() const {
  Observation o;
  o.time = time_;
  const int g = scene_.gripper_body;
  o.robot.pose.position = tcp();
  o.robot.pose.orientation = Eigen::Quaterniond(data_->xquat[4 * g], data_->xquat[4 * g + 1],
                                                data_->xquat[4 * g + 2], data_->xquat[4 * g + 3]);
  // the soft joint limits let a finger pass its range slightly under contact: report [0, 1]
  o.robot.gripper = std::clamp(
      0.5 * (data_->qpos[scene_.finger_joint_qpos[0]] + data_->qpos[scene_.finger_joint_qpos[1]]) /
          GripperGeometry::kFingerTravel,
      0.0, 1.0);
  for (int h = 0; h < 2; ++h) {
    const int b = scene_.hand_body[h];
    o.hands[h].position = Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * b);
    o.hands[h].orientation = Eigen::Quaterniond(data_->xquat[4 * b], data_->xquat[4 * b + 1],
                                                data_->xquat[4 * b + 2], data_->xquat[4 * b + 3]);
  }
  for (int b : scene_.object_body) {
    EePose pose;
    pose.position = Eigen::Map<const Eigen::Vector3d>(data_->xpos + 3 * b);
    pose.orientation = Eigen::Quaterniond(data_->xquat[4 * b], data_->xquat[4 * b + 1],
                                          data_->xquat[4 * b + 2], data_->xquat[4 * b + 3]);
    o.objects.push_back(pose);
  }
  return o;
}

GroundTruth Env::ground_truth() const {
  GroundTruth t;
  t.phase = collaborator_->phase();
  t.signal[0] = hands_.signal[0];
  t.signal[1] = hands_.signal[1];
  t.next_step = static_cast<int>(next_step_);
  t.robot_holding = robot_holding_;
  t.hand_holding[0] = hands_.holding[0];
  t.hand_holding[1] = hands_.holding[1];
  t.intent = intent_;
  return t;
}

}  // namespace tandem::sim
