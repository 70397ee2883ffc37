#pragma once
// Euler integration of a flow-matching velocity field in openpi's convention (SPEC §6-§7).

#include <vector>

#include "tandem/policy/chunk_codec.hpp"

namespace tandem {

/// Flow sampling bound to one encoded observation: t = 1 is noise, t = 0 data,
/// x_t = t eps + (1 - t) a, the network predicts v ~ eps - a. Step tau (S..1) runs at t = tau / S;
/// x^ = x_t - t v and x <- x - v / S.
class FlowSampler final : public Sampler {
 public:
  /// Throws ConfigError for steps < 1.
  FlowSampler(int steps, Denoiser velocity, ChunkCodec codec);

  [[nodiscard]] int steps() const override { return steps_; }
  [[nodiscard]] int horizon() const override { return codec_.horizon; }
  [[nodiscard]] ActionMask mask() const override { return codec_.mask; }
  [[nodiscard]] ParticleBatch prior(int particles, Rng& rng) override;
  [[nodiscard]] ParticleBatch predict(const ParticleBatch& x, int tau) override;
  [[nodiscard]] std::vector<ActionChunk> clean(const ParticleBatch& x,
                                               const ParticleBatch& prediction, int tau) override;
  void step(ParticleBatch& x, const ParticleBatch& prediction, int tau, Rng& rng) override;
  [[nodiscard]] std::vector<ActionChunk> decode(const ParticleBatch& x) override;
  [[nodiscard]] ParticleBatch clean_normalized(const ParticleBatch& x,
                                               const ParticleBatch& prediction, int tau) override;
  [[nodiscard]] ParticleBatch shift_clean(const ParticleBatch& prediction,
                                          const ParticleBatch& shift, int tau) override;
  [[nodiscard]] Eigen::RowVectorXd encode(const ActionChunk& chunk) override;

  /// The flow time of step tau: tau / S.
  [[nodiscard]] double time(int tau) const { return static_cast<double>(tau) / steps_; }

 private:
  int steps_;
  Denoiser velocity_;
  ChunkCodec codec_;
};

}  // namespace tandem
