#include "tandem/control/executor.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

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
}  // namespace

void Executor::reset(const RobotState& state, double now) {
  // forget the old episode first, so that a refused start cannot resume it
  pending_.reset();
  queue_.clear();
  chunk_count_ = 0;
  last_tick_.reset();
  require_finite_time(now, "the reset time");
  filter_.reset(state);
  last_tick_ = now;
}

bool Executor::needs_chunk() const {
  if (pending_) return false;
  const double remaining = static_cast<double>(queue_.size()) * config_.control_period();
  if (config_.mode == InferenceMode::kBlocking) return queue_.empty();
  // ask at the last tick from which a chunk with the expected latency still arrives in time
  return remaining < config_.latency_s + config_.control_period() - 1e-9;
}

void Executor::submit(const ActionChunk& chunk, const ActionMask& mask, const RobotState& reference,
                      double ready_at) {
  if (chunk.rows() < config_.t_pred) {
    throw DataError(fmt::format("executor: expected a chunk of T_p = {} actions x {}, got {} x {}",
                                config_.t_pred, kStateDim, chunk.rows(), chunk.cols()));
  }
  require_finite_time(ready_at, "a chunk's ready_at");
  pending_ = Pending{to_absolute(chunk.topRows(config_.t_pred), mask, reference), ready_at};
}

void Executor::install(const Pending& pending, ExecutorStep& out) {
  int t_s = 1;
  if (config_.align && chunk_count_ > 0) {
    t_s = align_chunk(pending.absolute.topRows(config_.t_exec), filter_.last_command().head<3>(),
                      config_.max_truncation);
  }
  queue_.clear();
  for (int h = t_s; h <= config_.t_exec; ++h) {
    queue_.push_back({pending.absolute.row(h - 1).transpose(), chunk_count_, h});
  }
  out.aligned_start = t_s;
  ++chunk_count_;
}

ExecutorStep Executor::hold(SafetyEventKind reason, std::string detail,
                            const std::optional<MeasuredScene>& measured) {
  // a chunk predicted before the fault may no longer fit the robot: ask for a fresh one
  queue_.clear();
  pending_.reset();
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
                            std::span<const Eigen::Vector3d> hands) {
  if (!filter_.started() || !last_tick_) {
    throw SafetyError("executor: reset() must succeed before step(); there is no safe command");
  }
  require_finite_time(now, "the tick time");
  // a clock that jumps back would hold a pending chunk (and the robot) until it caught up
  if (now < *last_tick_) {
    throw SafetyError(fmt::format(
        "executor: the tick time went back from {} s to {} s; reset() starts a new clock",
        *last_tick_, now));
  }
  last_tick_ = now;
  if (!observed.is_finite()) {
    return hold(SafetyEventKind::kNonFiniteObservation,
                fmt::format("observed state [{}] has NaN/Inf", fmt::join(observed.vector(), ", ")));
  }
  ExecutorStep out;
  // a chunk due exactly on a tick must not miss it by a rounding error in the caller's clock
  if (pending_ && now + 1e-9 >= pending_->ready_at) {
    install(*pending_, out);
    pending_.reset();
  }
  const MeasuredScene measured{observed.pose.position, hands, now};
  if (queue_.empty()) {
    // held targets are checked too: the arm may have been pushed, or a hand come close
    FilteredCommand held = filter_.filter(filter_.last_command(), measured);
    out.command = held.command;
    out.events = std::move(held.events);
    out.holding = true;
    return out;
  }
  const Queued next = queue_.front();
  queue_.pop_front();
  FilteredCommand filtered = filter_.filter(next.target, measured);
  out.command = filtered.command;
  out.events = std::move(filtered.events);
  out.chunk = next.chunk;
  out.step_in_chunk = next.h;
  return out;
}

}  // namespace tandem
