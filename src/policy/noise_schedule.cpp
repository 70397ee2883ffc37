#include "tandem/policy/noise_schedule.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tandem/core/error.hpp"

namespace tandem {

double squared_cosine_alpha_bar(double s) {
  const double c = std::cos((s + 0.008) / 1.008 * std::numbers::pi / 2.0);
  return c * c;
}

NoiseSchedule NoiseSchedule::squared_cosine(int train_steps) {
  if (train_steps < 1) {
    throw ConfigError(fmt::format("diffusion.train_steps must be >= 1, got {}", train_steps));
  }
  NoiseSchedule s;
  const double t = train_steps;
  double product = 1.0;
  for (int i = 0; i < train_steps; ++i) {
    const double beta = std::min(
        1.0 - squared_cosine_alpha_bar((i + 1) / t) / squared_cosine_alpha_bar(i / t), 0.999);
    product *= 1.0 - beta;
    s.betas_.push_back(beta);
    s.alphas_cumprod_.push_back(product);
  }
  return s;
}

double NoiseSchedule::alpha_bar(int t) const {
  if (t < 0) return 1.0;
  return alphas_cumprod_.at(static_cast<std::size_t>(t));
}

std::vector<int> ddim_timesteps(int train_steps, int inference_steps) {
  if (inference_steps < 1 || inference_steps > train_steps) {
    throw ConfigError(
        fmt::format("diffusion.inference_steps must be in 1..train_steps = 1..{}, got {}",
                    train_steps, inference_steps));
  }
  const int ratio = train_steps / inference_steps;
  std::vector<int> timesteps;
  for (int i = inference_steps - 1; i >= 0; --i) timesteps.push_back(i * ratio);
  return timesteps;
}

}  // namespace tandem
