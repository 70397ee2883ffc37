#pragma once
// Real-Time Chunking (Black et al. 2025): the next chunk is sampled with the actions that run
// during the inference delay frozen and the rest of the previous plan inpainted by soft-masked
// guidance through the predicted clean sample (docs/transitions.md).

#include <vector>

#include "tandem/steering/sampler.hpp"

namespace tandem {

/// The soft mask W over the chunk's steps.
enum class PrefixSchedule {
  kOnes,    ///< 1 before `end`
  kZeros,   ///< 1 before `start` (a hard mask on the frozen actions)
  kLinear,  ///< 1 before `start`, then c_i = (end - i) / (end - start + 1) down to `end`
  kExp,     ///< 1 before `start`, then c_i (e^c_i - 1) / (e - 1) (the paper's default)
};

/// RTC settings; defaults are the Kinetix reference's.
struct RtcConfig {
  double max_guidance = 5.0;  ///< beta, the clip of the guidance weight
  PrefixSchedule schedule = PrefixSchedule::kExp;
  /// Throws ConfigError unless max_guidance is finite and >= 0.
  void validate() const;
};

/// W_i for i in 0..horizon-1, with `start` clamped to `end` (start = d, end = the previous plan's
/// rows). Throws ConfigError unless 0 <= start and 0 <= end <= horizon.
[[nodiscard]] std::vector<double> prefix_weights(int start, int end, int horizon,
                                                 PrefixSchedule schedule);

/// The guidance weight at paper time `tau` (0 = noise, 1 = data):
/// min(beta, (tau^2 + (1 - tau)^2) / (tau (1 - tau))), beta at tau = 0.
[[nodiscard]] double rtc_guidance_weight(double tau, double max_guidance);

/// A sampler whose model output is guided toward a target chunk: with x^ the inner sampler's
/// predicted clean sample and t = tau / S its noise level (1 = noise), e = W (Y - x^) and the
/// output moves x^ by w t e, with w = rtc_guidance_weight(1 - t). For the flow sampler this is
/// LeRobot's guided velocity v - w e (the identity Jacobian: no backpropagation through the
/// network). FK steering runs over it as over any sampler.
class RtcSampler final : public Sampler {
 public:
  /// `target`: the previous plan in the inner sampler's action space, row 0 for the request's
  /// step, at most T_p rows (fewer leave the rest free); `delay_steps`: d. Throws ConfigError for
  /// an invalid config or a target with more rows than T_p.
  RtcSampler(Sampler& inner, const ActionChunk& target, int delay_steps, const RtcConfig& config);

  [[nodiscard]] int steps() const override { return inner_.steps(); }
  [[nodiscard]] int horizon() const override { return inner_.horizon(); }
  [[nodiscard]] ActionMask mask() const override { return inner_.mask(); }
  [[nodiscard]] ParticleBatch prior(int particles, Rng& rng) override {
    return inner_.prior(particles, rng);
  }
  /// The guided model output.
  [[nodiscard]] ParticleBatch predict(const ParticleBatch& x, int tau) override;
  [[nodiscard]] std::vector<ActionChunk> clean(const ParticleBatch& x,
                                               const ParticleBatch& prediction, int tau) override {
    return inner_.clean(x, prediction, tau);
  }
  void step(ParticleBatch& x, const ParticleBatch& prediction, int tau, Rng& rng) override {
    inner_.step(x, prediction, tau, rng);
  }
  [[nodiscard]] std::vector<ActionChunk> decode(const ParticleBatch& x) override {
    return inner_.decode(x);
  }

  /// W per normalised value (each step's weight repeated over its action dimensions).
  [[nodiscard]] const Eigen::RowVectorXd& weights() const { return weights_; }

 private:
  Sampler& inner_;
  RtcConfig config_;
  Eigen::RowVectorXd target_;   ///< Y, normalised
  Eigen::RowVectorXd weights_;  ///< W
};

}  // namespace tandem
