#include "tandem/control/executor.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "tandem/control/aligner.hpp"
#include "tandem/core/error.hpp"

namespace tandem {

void ExecutorConfig::validate() const {
  if (t_pred < 1)
    throw ConfigError(fmt::format("executor.t_pred (T_p) must be >= 1, got {}", t_pred));
  if (t_exec < 1 || t_exec > t_pred) {
    throw ConfigError(
        fmt::format("executor.t_exec (T_a) must be in 1..T_p = 1..{}, got {}", t_pred, t_exec));
  }
  if (max_truncation < 1) {
    throw ConfigError(
        fmt::format("executor.max_truncation (k) must be >= 1, got {}", max_truncation));
  }
  if (!std::isfinite(policy_rate_hz) || policy_rate_hz <= 0.0) {
    throw ConfigError(
        fmt::format("executor.policy_rate_hz must be positive, got {}", policy_rate_hz));
  }
  if (!std::isfinite(speed) || speed <= 0.0) {
    throw ConfigError(fmt::format("executor.speed must be positive, got {}", speed));
  }
  if (!std::isfinite(latency_s) || latency_s < 0.0) {
    throw ConfigError(fmt::format("executor.latency_s must be >= 0 seconds, got {}", latency_s));
  }
  if (!std::isfinite(ensemble_decay) || ensemble_decay < 0.0) {
    throw ConfigError(
        fmt::format("executor.ensemble_decay (m) must be >= 0, got {}", ensemble_decay));
  }
  if (!(queue_threshold >= 0.0 && queue_threshold <= 1.0)) {
    throw ConfigError(
        fmt::format("executor.queue_threshold (g) must be in [0, 1], got {}", queue_threshold));
  }
}

double aggregate_old_weight(Aggregate aggregate) {
  switch (aggregate) {
    case Aggregate::kWeightedAverage:
      return 0.3;
    case Aggregate::kLatestOnly:
      return 0.0;
    case Aggregate::kAverage:
      return 0.5;
    case Aggregate::kConservative:
      return 0.7;
  }
  return 0.0;
}

Executor::Executor(const ExecutorConfig& config, const SafetyLimits& limits)
    : config_((config.validate(), config)), filter_(limits, config_.control_period()) {}

void Executor::set_expected_latency(double latency_s) {
  ExecutorConfig c = config_;
  c.latency_s = latency_s;
  c.validate();
  config_ = c;
}

namespace {

void require_finite_time(double t, const char* what) {
  if (!std::isfinite(t)) {
    throw SafetyError(fmt::format("executor: {} is {}; the control clock must be finite", what, t));
  }
}

// Weighted mean of absolute targets; the quaternions are sign-aligned to the first and
// renormalised, since their componentwise mean is not a rotation.
StateVector blend_targets(const std::vector<StateVector>& targets,
                          const std::vector<double>& weights) {
  StateVector sum = StateVector::Zero();
  double total = 0.0;
  const Eigen::Vector4d first = targets.front().segment<4>(kQx);
  for (std::size_t i = 0; i < targets.size(); ++i) {
    StateVector t = targets[i];
    if (t.segment<4>(kQx).dot(first) < 0.0) t.segment<4>(kQx) = -t.segment<4>(kQx);
    sum += weights[i] * t;
    total += weights[i];
  }
  sum /= total;
  const double norm = sum.segment<4>(kQx).norm();
  if (norm > 1e-12) sum.segment<4>(kQx) /= norm;
  return sum;
}

}  // namespace

void Executor::clear_plan() {
  pending_.reset();
  queue_.clear();
  newest_.reset();
  ensemble_.clear();
}

void Executor::stop() {
  clear_plan();
  chunk_count_ = 0;
  step_ = 0;
  last_tick_.reset();
}

void Executor::reset(const RobotState& state, double now) {
  stop();  // first, so that a refused start cannot resume the old episode
  require_finite_time(now, "the reset time");
  filter_.reset(state);
  last_tick_ = now;
}

bool Executor::needs_chunk() const {
  if (pending_) return false;
  switch (config_.transition) {
    case Transition::kTemporalEnsemble:
      return true;
    case Transition::kAggregate:
      // LeRobot's client sends, then observes, at tick n; tandem observes before sending at tick
      // n + 1, the same moment: its queue then holds what LeRobot's holds after the pop
      return static_cast<double>(queue_.size()) <= config_.queue_threshold * config_.t_pred;
    case Transition::kRtc:
      return !newest_ || queue_.empty() || step_ - newest_->row0_step >= config_.t_exec;
    case Transition::kAlign:
    case Transition::kRollForward:
      break;
  }
  const double remaining = static_cast<double>(queue_.size()) * config_.control_period();
  if (config_.mode == InferenceMode::kBlocking) return queue_.empty();
  // ask at the last tick from which a chunk with the expected latency still arrives in time
  return remaining < config_.latency_s + config_.control_period() - 1e-9;
}

ChunkContext Executor::context() const {
  ChunkContext c;
  c.delay_steps = static_cast<int>(std::ceil(config_.latency_s / config_.control_period() - 1e-9));
  if (newest_) {
    const long first = step_ - newest_->row0_step;
    if (first >= 0 && first < newest_->absolute.rows()) {
      c.planned = newest_->absolute.bottomRows(newest_->absolute.rows() - first);
    }
  }
  if (config_.transition == Transition::kRollForward && !queue_.empty())
    c.execution_state = queue_.back().target;
  return c;
}

void Executor::submit(const ActionChunk& chunk, const ActionMask& mask, const RobotState& reference,
                      double ready_at, std::optional<long> requested_at_step) {
  if (chunk.rows() < config_.t_pred) {
    throw DataError(fmt::format("executor: expected a chunk of T_p = {} actions x {}, got {} x {}",
                                config_.t_pred, kStateDim, chunk.rows(), chunk.cols()));
  }
  require_finite_time(ready_at, "a chunk's ready_at");
  pending_ = Pending{to_absolute(chunk.topRows(config_.t_pred), mask, reference), ready_at,
                     requested_at_step.value_or(step_)};
}

void Executor::merge_aggregate(const Pending& pending, long now_step) {
  // LeRobot stamps action j with i0 + j, i0 the last executed step; the new queue holds the
  // incoming actions only, each step the old queue also holds merged as f(old, new)
  const long i0 = std::max(pending.requested_at - 1, 0L);
  const double w_old = aggregate_old_weight(config_.aggregate);
  std::deque<Queued> merged;
  for (int j = 0; j < config_.t_pred; ++j) {
    const long step = i0 + j;
    if (step < now_step) continue;  // executed already
    StateVector target = pending.absolute.row(j).transpose();
    for (const Queued& old : queue_) {
      if (old.step == step) target = blend_targets({old.target, target}, {w_old, 1.0 - w_old});
    }
    merged.push_back({target, chunk_count_, j + 1, step});
  }
  queue_ = std::move(merged);
  newest_ = Stamped{pending.absolute, i0, chunk_count_};
}

void Executor::install(const Pending& pending, long step, ExecutorStep& out) {
  int first_row = 0;  // 0-based row executed at this step
  switch (config_.transition) {
    case Transition::kAlign:
    case Transition::kRollForward: {
      int t_s = 1;
      if (config_.transition == Transition::kAlign && config_.align && chunk_count_ > 0) {
        t_s = align_chunk(pending.absolute.topRows(config_.t_exec),
                          filter_.last_command().head<3>(), config_.max_truncation);
      }
      queue_.clear();
      for (int h = t_s; h <= config_.t_exec; ++h) {
        queue_.push_back(
            {pending.absolute.row(h - 1).transpose(), chunk_count_, h, step + (h - t_s)});
      }
      newest_ = Stamped{pending.absolute, step - (t_s - 1), chunk_count_};
      first_row = t_s - 1;
      break;
    }
    case Transition::kRtc: {
      // the rows before the arrival were the delay's: the previous chunk executed them
      const long offset = step - pending.requested_at;
      queue_.clear();
      for (long r = std::max(offset, 0L); r < config_.t_pred; ++r) {
        queue_.push_back({pending.absolute.row(r).transpose(), chunk_count_,
                          static_cast<int>(r + 1), pending.requested_at + r});
      }
      newest_ = Stamped{pending.absolute, pending.requested_at, chunk_count_};
      first_row = static_cast<int>(std::clamp<long>(offset, 0, config_.t_pred));
      break;
    }
    case Transition::kTemporalEnsemble:
      newest_ = Stamped{pending.absolute, pending.requested_at, chunk_count_};
      ensemble_.push_back(*newest_);
      while (!ensemble_.empty() && ensemble_.front().row0_step + config_.t_pred <= step)
        ensemble_.pop_front();
      first_row =
          static_cast<int>(std::clamp<long>(step - pending.requested_at, 0, config_.t_pred));
      break;
    case Transition::kAggregate:
      merge_aggregate(pending, step);
      first_row = static_cast<int>(std::clamp<long>(step - newest_->row0_step, 0, config_.t_pred));
      break;
  }
  out.aligned_start = first_row + 1;
  ++chunk_count_;
}

std::optional<Executor::Queued> Executor::ensembled(long step) const {
  // ACT: i = 0 is the oldest prediction for this step, w_i = exp(-m i)
  std::vector<StateVector> targets;
  std::vector<double> weights;
  const Stamped* newest = nullptr;
  for (const Stamped& c : ensemble_) {
    const long row = step - c.row0_step;
    if (row < 0 || row >= config_.t_pred) continue;
    weights.push_back(std::exp(-config_.ensemble_decay * static_cast<double>(targets.size())));
    targets.push_back(c.absolute.row(row).transpose());
    newest = &c;
  }
  if (targets.empty()) return std::nullopt;
  return Queued{blend_targets(targets, weights), newest->chunk,
                static_cast<int>(step - newest->row0_step + 1), step};
}

ExecutorStep Executor::hold(SafetyEventKind reason, std::string detail,
                            const std::optional<MeasuredScene>& measured) {
  if (!started()) {
    throw SafetyError("executor: reset() must succeed before hold(); there is no safe command");
  }
  // a chunk predicted before the fault may no longer fit the robot: ask for a fresh one
  clear_plan();
  FilteredCommand held = filter_.hold(reason, std::move(detail));
  if (measured) {
    // a sound measurement: the held target still keeps the tracking bound and the separation
    FilteredCommand checked = filter_.filter(held.command, *measured);
    held.command = checked.command;
    held.events.insert(held.events.end(), checked.events.begin(), checked.events.end());
  }
  ExecutorStep out;
  out.command = held.command;
  out.holding = true;
  out.events = std::move(held.events);
  return out;
}

ExecutorStep Executor::step(const RobotState& observed, double now,
                            std::span<const Eigen::Vector3d> hands,
                            std::optional<double> measured_at) {
  if (!started()) {
    throw SafetyError("executor: reset() must succeed before step(); there is no safe command");
  }
  require_finite_time(now, "the tick time");
  if (measured_at) require_finite_time(*measured_at, "the measurement time");
  // a clock that jumps back would hold a pending chunk (and the robot) until it caught up
  if (now < *last_tick_) {
    throw SafetyError(fmt::format(
        "executor: the tick time went back from {} s to {} s; reset() starts a new clock",
        *last_tick_, now));
  }
  last_tick_ = now;
  const long step = step_++;
  if (!observed.is_finite()) {
    return hold(SafetyEventKind::kNonFiniteObservation,
                fmt::format("observed state [{}] has NaN/Inf", fmt::join(observed.vector(), ", ")));
  }
  ExecutorStep out;
  // roll-forward's chunk starts from the state its predecessor's last action commands: it waits
  // until that action has run (VLASH switches when the chunk index wraps to 0)
  const bool predecessor_done =
      config_.transition != Transition::kRollForward || queue_.empty() || queue_.back().step < step;
  // a chunk due exactly on a tick must not miss it by a rounding error in the caller's clock
  if (pending_ && predecessor_done && now + 1e-9 >= pending_->ready_at) {
    const Pending arrived = std::move(*pending_);
    pending_.reset();
    install(arrived, step, out);
  }
  std::optional<Queued> due;
  if (config_.transition == Transition::kTemporalEnsemble) {
    due = ensembled(step);
  } else {
    while (!queue_.empty() && queue_.front().step < step) queue_.pop_front();
    if (!queue_.empty() && queue_.front().step == step) {
      due = queue_.front();
      queue_.pop_front();
    }
  }
  const MeasuredScene measured{observed.pose.position, hands, measured_at.value_or(now)};
  if (!due) {
    // held targets are checked too: the arm may have been pushed, or a hand come close
    FilteredCommand held = filter_.filter(filter_.last_command(), measured);
    out.command = held.command;
    out.events = std::move(held.events);
    out.holding = true;
    return out;
  }
  FilteredCommand filtered = filter_.filter(due->target, measured);
  out.command = filtered.command;
  out.events = std::move(filtered.events);
  out.chunk = due->chunk;
  out.step_in_chunk = due->h;
  return out;
}

}  // namespace tandem
