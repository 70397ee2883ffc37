#include "tandem/steering/rtc.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tandem/core/error.hpp"

namespace tandem {

void RtcConfig::validate() const {
  if (!std::isfinite(max_guidance) || max_guidance < 0.0) {
    throw ConfigError(fmt::format("rtc.max_guidance must be >= 0, got {}", max_guidance));
  }
}

std::vector<double> prefix_weights(int start, int end, int horizon, PrefixSchedule schedule) {
  if (start < 0 || end < 0 || end > horizon) {
    throw ConfigError(
        fmt::format("RTC prefix: need 0 <= start and 0 <= end <= horizon = {}, got start {} end {}",
                    horizon, start, end));
  }
  start = std::min(start, end);
  std::vector<double> w(static_cast<std::size_t>(horizon), 0.0);
  for (int i = 0; i < end; ++i) {
    double& wi = w[static_cast<std::size_t>(i)];
    if (i < start || schedule == PrefixSchedule::kOnes) {
      wi = 1.0;
      continue;
    }
    const double c = static_cast<double>(end - i) / (end - start + 1);
    switch (schedule) {
      case PrefixSchedule::kZeros:
        wi = 0.0;
        break;
      case PrefixSchedule::kLinear:
        wi = c;
        break;
      case PrefixSchedule::kExp:
        wi = c * std::expm1(c) / (std::numbers::e - 1.0);
        break;
      case PrefixSchedule::kOnes:
        break;
    }
  }
  return w;
}

double rtc_guidance_weight(double tau, double max_guidance) {
  if (tau <= 0.0) return max_guidance;  // (1 - tau) / tau is +inf: Kinetix clips it to beta
  if (tau >= 1.0) return 0.0;
  return std::min(max_guidance, (tau * tau + (1.0 - tau) * (1.0 - tau)) / (tau * (1.0 - tau)));
}

RtcSampler::RtcSampler(Sampler& inner, const ActionChunk& target, int delay_steps,
                       const RtcConfig& config)
    : inner_(inner), config_(config) {
  config_.validate();
  const int horizon = inner_.horizon();
  const int rows = static_cast<int>(target.rows());
  if (rows > horizon) {
    throw ConfigError(
        fmt::format("RTC: the previous plan has {} rows, the chunk only {}", rows, horizon));
  }
  if (delay_steps < 0)
    throw ConfigError(fmt::format("RTC: the delay must be >= 0 steps, got {}", delay_steps));
  // rows past the plan get weight 0; any value encodes there
  ActionChunk padded = ActionChunk::Zero(horizon, kStateDim);
  for (int i = 0; i < horizon && rows > 0; ++i) padded.row(i) = target.row(std::min(i, rows - 1));
  target_ = inner_.encode(padded);
  const std::vector<double> w = prefix_weights(delay_steps, rows, horizon, config_.schedule);
  const int dim = static_cast<int>(target_.size()) / horizon;
  weights_.resize(target_.size());
  for (int i = 0; i < horizon; ++i) weights_.segment(i * dim, dim).setConstant(w[i]);
}

ParticleBatch RtcSampler::predict(const ParticleBatch& x, int tau) {
  const ParticleBatch prediction = inner_.predict(x, tau);
  const double t = static_cast<double>(tau) / inner_.steps();  // openpi time: 1 = noise
  const double weight = rtc_guidance_weight(1.0 - t, config_.max_guidance);
  const ParticleBatch clean = inner_.clean_normalized(x, prediction, tau);
  ParticleBatch error = (-clean).rowwise() + target_;
  error.array().rowwise() *= weights_.array();
  return inner_.shift_clean(prediction, weight * t * error, tau);
}

}  // namespace tandem
