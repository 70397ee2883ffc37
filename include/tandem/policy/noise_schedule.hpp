#pragma once
// The DDPM squared-cosine schedule and DDIM's timesteps, as diffusers defines them (SPEC §7).

#include <vector>

namespace tandem {

/// alpha-bar of the continuous squared-cosine schedule at s in [0, 1]:
/// cos^2(((s + 0.008) / 1.008) * pi / 2).
[[nodiscard]] double squared_cosine_alpha_bar(double s);

/// A discrete DDPM noise schedule of T training steps (diffusers' "squaredcos_cap_v2").
class NoiseSchedule {
 public:
  /// beta_i = min(1 - abar((i + 1) / T) / abar(i / T), 0.999); alphas_cumprod = cumprod(1 - beta).
  /// Throws ConfigError for T < 1.
  static NoiseSchedule squared_cosine(int train_steps);
  /// T.
  [[nodiscard]] int train_steps() const { return static_cast<int>(betas_.size()); }
  [[nodiscard]] const std::vector<double>& betas() const { return betas_; }
  /// alpha-bar_t for t = 0..T-1.
  [[nodiscard]] const std::vector<double>& alphas_cumprod() const { return alphas_cumprod_; }
  /// alpha-bar_t, and 1 for t < 0 (diffusers' set_alpha_to_one: the step past the end).
  [[nodiscard]] double alpha_bar(int t) const;

 private:
  std::vector<double> betas_;
  std::vector<double> alphas_cumprod_;
};

/// DDIM's "leading" timesteps for S inference steps over T training steps, first to last:
/// (arange(S) * (T / S)) reversed, e.g. 90, 80, ..., 0 for T = 100, S = 10. Throws ConfigError
/// unless 1 <= S <= T.
[[nodiscard]] std::vector<int> ddim_timesteps(int train_steps, int inference_steps);

}  // namespace tandem
