#include "tandem/sim/execution_noise.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem::sim {

namespace {

void require_range(const Range& r, const char* field) {
  if (!(std::isfinite(r.low) && std::isfinite(r.high) && r.low >= 0.0 && r.high >= r.low &&
        r.high <= 60.0)) {
    throw ConfigError(
        fmt::format("{} must be 0 <= low <= high <= 60 s, got [{}, {}]", field, r.low, r.high));
  }
}

}  // namespace

void ExecutionNoiseConfig::validate() const {
  if (!(position_sd >= 0.0 && position_sd <= 0.2)) {
    throw ConfigError(
        fmt::format("execution noise: position_sd must be in [0, 0.2] m, got {}", position_sd));
  }
  if (!(time_constant > 0.0 && time_constant <= 60.0)) {
    throw ConfigError(
        fmt::format("execution noise: time_constant must be in (0, 60] s, got {}", time_constant));
  }
  if (!(full_offset_speed > 0.0 && full_offset_speed <= 10.0)) {
    throw ConfigError(fmt::format(
        "execution noise: full_offset_speed must be in (0, 10] m/s, got {}", full_offset_speed));
  }
  if (!(reclose_probability >= 0.0 && reclose_probability <= 1.0)) {
    throw ConfigError(
        fmt::format("execution noise: reclose_probability must be a probability in [0, 1], got {}",
                    reclose_probability));
  }
  require_range(reclose_after, "execution noise: reclose_after");
  require_range(reclose_for, "execution noise: reclose_for");
}

ExecutionNoise::ExecutionNoise(const ExecutionNoiseConfig& config, std::uint64_t seed)
    : config_((config.validate(), config)), rng_(seed) {}

StateVector ExecutionNoise::perturb(const StateVector& commanded, const Observation& observed,
                                    const std::vector<Event>& events) {
  const double now = observed.time;
  const double dt = last_time_ < 0.0 ? 0.0 : std::max(0.0, now - last_time_);
  last_time_ = now;
  StateVector executed = commanded;

  if (config_.position_sd > 0.0 && dt > 0.0) {
    // exact discretisation of the Ornstein-Uhlenbeck process: stationary sd whatever the rate
    const double keep = std::exp(-dt / config_.time_constant);
    const double fresh = config_.position_sd * std::sqrt(1.0 - keep * keep);
    const Eigen::Vector3d axis_scale(1.0, 1.0, 0.5);
    for (int i = 0; i < 3; ++i) {
      offset_[i] = keep * offset_[i] + fresh * axis_scale[i] * rng_.normal();
    }
    // full while the teleoperator moves, fading as it slows down: grasps, hand-overs and waits
    // happen where it stands still, so they stay exact and the demos still complete
    const double speed = (commanded.head<3>() - last_command_).norm() / dt;
    executed.head<3>() += offset_ * std::min(1.0, speed / config_.full_offset_speed);
  }
  last_command_ = commanded.head<3>();

  // the simulator's own word for a release into the person's hand: its hand-over event
  for (const Event& e : events) {
    if (e.kind == EventKind::kHandover && rng_.chance(config_.reclose_probability)) {
      reclose_from_ = e.time + draw_uniform(config_.reclose_after, rng_);
      reclose_until_ = reclose_from_ + draw_uniform(config_.reclose_for, rng_);
    }
  }
  const bool open = commanded[kGripper] >= 0.5;
  if (!open) reclose_from_ = reclose_until_ = -1.0;  // a new grasp: nothing left to perturb
  if (open && now >= reclose_from_ && now < reclose_until_) executed[kGripper] = 0.0;
  return executed;
}

}  // namespace tandem::sim
