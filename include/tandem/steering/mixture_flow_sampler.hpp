#pragma once
// A flow-matching sampler whose data distribution is a Gaussian mixture over chunks, with the
// exact (closed-form) velocity field: a reference policy for tests, benchmarks and the demo.

#include <vector>

#include "tandem/steering/sampler.hpp"

namespace tandem {

/// One mixture component: weight pi_k, mean chunk mu_k, isotropic standard deviation sigma_k.
struct MixtureComponent {
  double weight = 1.0;
  ActionChunk mean;
  double stddev = 0.01;
};

/// Flow matching in openpi's convention (x_t = t eps + (1 - t) a, t = 1 noise, t = 0 data,
/// u = eps - a) over a Gaussian-mixture data distribution in action space. The exact velocity is
/// v(x, t) = sum_k w_k(x, t) (E[eps | x, k] - E[a | x, k]); x^ = x - t v is then E[a | x];
/// Euler steps x <- x - v / S run from t = 1 to 0.
class MixtureFlowSampler final : public Sampler {
 public:
  /// Throws ConfigError when there are no components, weights are not positive, means differ in
  /// shape or a stddev is not positive.
  MixtureFlowSampler(std::vector<MixtureComponent> components, const ActionMask& mask,
                     int steps = 10);

  [[nodiscard]] int steps() const override { return steps_; }
  [[nodiscard]] int horizon() const override { return horizon_; }
  [[nodiscard]] ActionMask mask() const override { return mask_; }
  [[nodiscard]] ParticleBatch prior(int particles, Rng& rng) override;
  [[nodiscard]] ParticleBatch predict(const ParticleBatch& x, int tau) override;
  [[nodiscard]] std::vector<ActionChunk> clean(const ParticleBatch& x,
                                               const ParticleBatch& prediction, int tau) override;
  void step(ParticleBatch& x, const ParticleBatch& prediction, int tau, Rng& rng) override;
  [[nodiscard]] std::vector<ActionChunk> decode(const ParticleBatch& x) override;

  /// A waiting policy with action leakage: with probability `stay_weight` a chunk that stays put
  /// (zero position deltas), otherwise one that moves by `move` along a minimum-jerk profile;
  /// identity orientation, open gripper, isotropic `stddev`, delta-position mask. Component 0 is
  /// "stay", 1 is "move".
  [[nodiscard]] static MixtureFlowSampler stay_or_move(double stay_weight,
                                                       const Eigen::Vector3d& move, double stddev,
                                                       int horizon = 16, int steps = 10);

  /// Index of the component whose mean is nearest to `chunk` (to label samples in tests).
  [[nodiscard]] int nearest_component(const ActionChunk& chunk) const;

 private:
  [[nodiscard]] double time(int tau) const { return static_cast<double>(tau) / steps_; }

  std::vector<MixtureComponent> components_;
  std::vector<Eigen::RowVectorXd> flat_means_;
  ActionMask mask_;
  int steps_;
  int horizon_;
};

}  // namespace tandem
