#pragma once
// DDIM over an epsilon-predicting network (diffusers' DDIMScheduler.step, SPEC §6-§7).

#include <vector>

#include "tandem/policy/chunk_codec.hpp"
#include "tandem/policy/noise_schedule.hpp"

namespace tandem {

/// DDIM settings.
struct DdimConfig {
  int train_steps = 100;     ///< T of the squared-cosine schedule
  int inference_steps = 10;  ///< S
  double eta = 0.0;          ///< 0: deterministic DDIM; > 0 adds sigma z (copies diverge)
  /// Throws ConfigError naming the field when out of range.
  void validate() const;
};

/// DDIM sampling bound to one encoded observation. Step tau (S..1) runs at training timestep
/// ddim_timesteps()[S - tau]; x^ = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t), clipped when the
/// codec clips; x_prev = sqrt(abar_p) x^ + sqrt(1 - abar_p - sigma^2) eps + sigma z.
class DdimSampler final : public Sampler {
 public:
  /// Throws ConfigError for an invalid config.
  DdimSampler(const DdimConfig& config, Denoiser denoiser, ChunkCodec codec);

  [[nodiscard]] int steps() const override { return config_.inference_steps; }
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

  /// The training timestep of step tau.
  [[nodiscard]] int timestep(int tau) const;
  /// x^ in normalised space (clipped when the codec clips), one row per particle.
  [[nodiscard]] ParticleBatch predicted_clean(const ParticleBatch& x, const ParticleBatch& epsilon,
                                              int tau) const;

 private:
  DdimConfig config_;
  Denoiser denoiser_;
  ChunkCodec codec_;
  NoiseSchedule schedule_;
  std::vector<int> timesteps_;
};

}  // namespace tandem
