#include "tandem/runtime/controller.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <numeric>
#include <thread>

#include "tandem/core/error.hpp"

namespace tandem {

void ControllerConfig::validate() const {
  executor.validate();
  limits.validate();
  if (observations_per_command < 1) {
    throw ConfigError(fmt::format("controller.observations_per_command must be >= 1, got {}",
                                  observations_per_command));
  }
  if (!std::isfinite(history_s) || history_s < 0.0)
    throw ConfigError(fmt::format("controller.history_s must be >= 0 s, got {}", history_s));
  if (!std::isfinite(max_observation_age_s) || max_observation_age_s <= 0.0) {
    throw ConfigError(fmt::format("controller.max_observation_age_s must be > 0 s, got {}",
                                  max_observation_age_s));
  }
  if (!std::isfinite(max_tick_gap_s) || max_tick_gap_s < tick_period()) {
    throw ConfigError(
        fmt::format("controller.max_tick_gap_s must be at least one tick period ({} s), got {}",
                    tick_period(), max_tick_gap_s));
  }
  if (!std::isfinite(max_reply_age_s) || max_reply_age_s <= 0.0) {
    throw ConfigError(
        fmt::format("controller.max_reply_age_s must be > 0 s, got {}", max_reply_age_s));
  }
}

// One request at a time on a thread of its own; a reply to a request older than the newest
// reset or hold is dropped (its observation may no longer fit the robot).
struct Controller::Worker {
  struct Request {
    std::deque<ObservationFrame> history;
    ChunkContext context;
    RobotState reference;
    double requested_at = 0.0;
    long requested_step = 0;
    int generation = 0;
  };
  struct Reply {
    ChunkDecision decision;
    RobotState reference;
    double requested_at = 0.0;
    long requested_step = 0;
    int generation = 0;
    double wall_s = 0.0;
    std::exception_ptr error;
  };

  Worker(ChunkPolicy& policy, Rng& rng) : thread([this, &policy, &rng] { loop(policy, rng); }) {}
  ~Worker() {
    {
      std::lock_guard lock(mutex);
      stopping = true;
    }
    wake.notify_all();
    thread.join();
  }

  void loop(ChunkPolicy& policy, Rng& rng) {
    std::unique_lock lock(mutex);
    while (true) {
      wake.wait(lock, [&] { return stopping || request.has_value(); });
      if (stopping) return;
      Request r = std::move(*request);
      request.reset();
      lock.unlock();
      Reply out{{}, r.reference, r.requested_at, r.requested_step, r.generation, 0.0, nullptr};
      const auto start = std::chrono::steady_clock::now();
      try {
        out.decision = policy.decide(r.history, r.context, rng);
      } catch (...) {
        out.error = std::current_exception();
      }
      out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      lock.lock();
      reply = std::move(out);
    }
  }

  std::mutex mutex;
  std::condition_variable wake;
  std::optional<Request> request;
  std::optional<Reply> reply;
  bool in_flight = false;  // touched by the control thread only
  int generation = 0;      // likewise
  bool stopping = false;
  std::thread thread;  // last: starts after the members above exist
};

namespace {

Executor make_executor(const ControllerConfig& c) {
  c.validate();
  return Executor(c.executor, c.limits);
}

}  // namespace

Controller::Controller(const ControllerConfig& config, ChunkPolicy& policy, Robot& robot, Rng& rng)
    : config_(config), policy_(policy), robot_(robot), rng_(rng), executor_(make_executor(config)) {
  if (policy_.horizon() < config_.executor.t_pred) {
    throw ConfigError(
        fmt::format("controller: the policy predicts {} actions, the executor needs T_p = {}",
                    policy_.horizon(), config_.executor.t_pred));
  }
  robot_.set_cameras(policy_.cameras());
  if (config_.inference == InferenceThread::kWorker)
    worker_ = std::make_unique<Worker>(policy_, rng_);
}

Controller::~Controller() = default;

void Controller::reset() {
  if (worker_) ++worker_->generation;  // whatever is in flight belongs to the old episode
  history_.clear();
  current_ = {};
  pending_ = {};
  has_pending_ = false;
  chunk_ = -1;
  tick_in_episode_ = 0;
  emergency_stopped_ = false;
  failed_replies_ = 0;
  late_replies_ = 0;
  const double now = robot_.now();
  const ObservationFrame frame = robot_.observe();
  last_tick_ = now;
  deadline_ = now;
  const double age = now - frame.time;
  if (std::isfinite(now) && !fresh(age)) {
    // e.g. an adapter that still returns the pose from before the arm was moved by hand
    executor_.stop();
    throw SafetyError(fmt::format(
        "controller: the measurement to start from is {} s old (at most {} s); the first tick "
        "with a fresh one starts from it",
        age, config_.max_observation_age_s));
  }
  // the executor refuses a non-finite time or state (SafetyError) before anything is kept
  executor_.reset(frame.robot, now);
}

bool Controller::fresh(double age_s) const {
  return std::abs(age_s) <= config_.max_observation_age_s;  // false for NaN
}

void Controller::emergency_stop(const std::string& reason) {
  if (emergency_stopped_) return;
  emergency_stopped_ = true;
  robot_.emergency_stop(reason);
}

double ControllerStats::policy_wall_s() const {
  return std::accumulate(policy_compute_s.begin(), policy_compute_s.end(), 0.0);
}

void Controller::count(const std::vector<SafetyEvent>& events) {
  for (const SafetyEvent& e : events) ++stats_.events[e.kind];
}

ControlTick Controller::hold_tick(ControlTick t, SafetyEventKind reason, std::string detail,
                                  bool measurement_sound) {
  if (worker_) ++worker_->generation;
  has_pending_ = false;
  if (!executor_.started()) {
    // no safe command exists (the last re-anchor failed): send nothing, the arm keeps its target
    t.events.push_back({reason, std::move(detail) + "; no safe command to send"});
    t.holding = true;
    count(t.events);
    return t;
  }
  std::optional<MeasuredScene> measured;
  if (measurement_sound)
    measured = MeasuredScene{t.frame.robot.pose.position, t.frame.hands, t.frame.time};
  const ExecutorStep held = executor_.hold(reason, std::move(detail), measured);
  t.command = held.command;
  t.holding = true;
  t.chunk = chunk_;
  t.decision = current_;
  t.events = held.events;
  t.command_tick = tick_in_episode_++ % config_.observations_per_command == 0;
  if (t.command_tick) {
    chunk_ = -1;
    t.chunk = -1;
    robot_.command(held.command);
    ++stats_.commands;
  }
  count(t.events);
  return t;
}

void Controller::request(const RobotState& reference, double now) {
  if (!worker_) {
    const auto start = std::chrono::steady_clock::now();
    try {
      pending_ = policy_.decide(history_, executor_.context(), rng_);
      executor_.submit(pending_.chunk, policy_.mask(), pending_.reference.value_or(reference),
                       now + config_.executor.latency_s);
    } catch (...) {
      emergency_stop("the policy failed");
      throw;
    }
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats_.policy_compute_s.push_back(wall);
    has_pending_ = true;
    ++stats_.chunks;
    stats_.inference_latency_s.push_back(config_.executor.latency_s);
    return;
  }
  {
    std::lock_guard lock(worker_->mutex);
    worker_->request = Worker::Request{history_, executor_.context(),    reference,
                                       now,      executor_.step_index(), worker_->generation};
  }
  worker_->in_flight = true;
  worker_->wake.notify_one();
}

std::optional<SafetyEvent> Controller::collect(double now) {
  if (!worker_ || !worker_->in_flight) return std::nullopt;
  std::optional<Worker::Reply> reply;
  {
    std::lock_guard lock(worker_->mutex);
    reply.swap(worker_->reply);
  }
  if (!reply) return std::nullopt;
  worker_->in_flight = false;
  stats_.policy_compute_s.push_back(reply->wall_s);
  failed_replies_ = reply->error ? failed_replies_ + 1 : 0;
  // asked before a reset or a hold: not this episode's, not even its failure, unless the policy
  // fails every time (holds between requests would otherwise hide it for ever)
  const bool earlier = reply->generation != worker_->generation;
  if (reply->error && (!earlier || failed_replies_ >= kRepeatsToGiveUp)) {
    emergency_stop("the policy failed");
    std::rethrow_exception(reply->error);
  }
  if (earlier) return std::nullopt;
  const double latency = now - reply->requested_at;
  if (!(latency <= config_.max_reply_age_s)) {
    if (++late_replies_ >= kRepeatsToGiveUp) {
      throw Error(fmt::format(
          "controller: {} policy replies in a row came more than {} s after their request (the "
          "last {:.3f} s): make inference faster or allow more (max_reply_age_s, "
          "--max-reply-age-ms)",
          late_replies_, config_.max_reply_age_s, latency));
    }
    return SafetyEvent{SafetyEventKind::kHold,
                       fmt::format("the policy's reply came {:.3f} s after its request (at most "
                                   "{} s): dropped, asking again",
                                   latency, config_.max_reply_age_s)};
  }
  late_replies_ = 0;
  // kAsync asks ahead by the slowest of the last 8 replies
  std::vector<double>& latencies = stats_.inference_latency_s;
  latencies.push_back(latency);
  executor_.set_expected_latency(*std::max_element(
      latencies.end() - static_cast<std::ptrdiff_t>(std::min<std::size_t>(latencies.size(), 8)),
      latencies.end()));
  pending_ = std::move(reply->decision);
  try {
    // e.g. too short
    executor_.submit(pending_.chunk, policy_.mask(), pending_.reference.value_or(reply->reference),
                     now, reply->requested_step);
  } catch (...) {
    emergency_stop("the policy's chunk was refused");
    throw;
  }
  has_pending_ = true;
  ++stats_.chunks;
  return std::nullopt;
}

ControlTick Controller::tick() {
  try {
    return unguarded_tick();
  } catch (const std::exception& e) {
    emergency_stop(fmt::format("the controller stopped: {}", e.what()));
    throw;
  } catch (...) {
    emergency_stop("the controller stopped on an unknown error");
    throw;
  }
}

ControlTick Controller::unguarded_tick() {
  ControlTick t;
  const double now = robot_.now();
  t.time = now;
  ++stats_.ticks;
  t.lateness_s = std::isfinite(now) ? std::max(0.0, now - deadline_) : 0.0;
  stats_.lateness_s.push_back(t.lateness_s);
  if (t.lateness_s >= config_.tick_period()) ++stats_.deadline_misses;
  t.frame = robot_.observe();
  t.command = executor_.last_command();

  const bool frame_finite = t.frame.robot.is_finite() && std::isfinite(t.frame.time);
  const double age = now - t.frame.time;
  const bool frame_fresh = fresh(age);
  const bool sound = std::isfinite(now) && frame_finite && frame_fresh;
  if (!std::isfinite(now) ||
      (last_tick_ && (now < *last_tick_ || now - *last_tick_ > config_.max_tick_gap_s))) {
    const std::string why =
        std::isfinite(now) && last_tick_
            ? fmt::format("the robot clock jumped from {} s to {} s", *last_tick_, now)
            : fmt::format("the robot clock reads {}", now);
    if (!sound) {
      // nothing to re-anchor at: hold the last command and wait for a sound tick
      return hold_tick(std::move(t), SafetyEventKind::kHold,
                       why + "; waiting for a sound measurement", false);
    }
    // a new clock: start over from the measurement, then hold there
    history_.clear();
    try {
      executor_.reset(t.frame.robot, now);
    } catch (const SafetyError& e) {
      return hold_tick(std::move(t), SafetyEventKind::kHold, why + "; " + e.what(), false);
    }
    last_tick_ = now;
    deadline_ = now;
    return hold_tick(std::move(t), SafetyEventKind::kHold,
                     why + "; re-anchored at the measured pose", true);
  }
  last_tick_ = now;
  if (!frame_finite) {
    return hold_tick(std::move(t), SafetyEventKind::kNonFiniteObservation,
                     "the robot reported a non-finite state or time", false);
  }
  if (!frame_fresh) {
    return hold_tick(std::move(t), SafetyEventKind::kHold,
                     fmt::format("the observation is {:.3f} s old (at most {} s)", age,
                                 config_.max_observation_age_s),
                     false);
  }
  if (!executor_.started()) {
    try {
      executor_.reset(t.frame.robot, now);
    } catch (const SafetyError& e) {
      return hold_tick(std::move(t), SafetyEventKind::kHold, e.what(), false);
    }
  }

  history_.push_back(t.frame);
  while (history_.size() > 1 && history_.front().time < now - config_.history_s - 1e-9)
    history_.pop_front();
  // at every tick: a reply is usable from the tick it arrived at
  const std::optional<SafetyEvent> dropped = collect(now);
  t.command_tick = tick_in_episode_++ % config_.observations_per_command == 0;
  if (t.command_tick) {
    if (executor_.needs_chunk() && !(worker_ && worker_->in_flight)) request(t.frame.robot, now);
    const ExecutorStep step = executor_.step(t.frame.robot, now, t.frame.hands, t.frame.time);
    if (step.aligned_start && has_pending_) {
      current_ = pending_;
      has_pending_ = false;
    }
    chunk_ = step.chunk;
    t.command = step.command;
    t.holding = step.holding;
    t.events = step.events;
    robot_.command(step.command);
    ++stats_.commands;
  } else {
    t.holding = true;
  }
  if (dropped) t.events.push_back(*dropped);
  t.chunk = chunk_;
  t.decision = current_;
  count(t.events);
  return t;
}

bool Controller::inference_pending() const {
  if (!worker_ || !worker_->in_flight) return false;
  std::lock_guard lock(worker_->mutex);
  return !worker_->reply.has_value();
}

void Controller::run(const std::function<bool(const ControlTick&)>& on_tick) {
  while (true) {
    const ControlTick t = tick();
    if (!on_tick(t)) return;
    const double period = config_.tick_period();
    deadline_ += period;
    // a late tick skips the deadlines it missed (counted as misses) instead of bursting through
    // them: a burst would send several speed-limit steps within milliseconds
    if (std::isfinite(t.time) && deadline_ < t.time + 0.5 * period) deadline_ = t.time + period;
    const RobotStatus status = robot_.wait_until(deadline_);
    if (status == RobotStatus::kFinished) return;
    if (status == RobotStatus::kRestarted) {
      try {
        reset();
      } catch (const SafetyError&) {
        // an unsafe restored state: the next ticks hold and re-anchor once it is sound
      }
    }
  }
}

}  // namespace tandem
