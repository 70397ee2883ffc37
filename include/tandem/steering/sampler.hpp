#pragma once
// The interface FK steering needs from any denoising sampler (DDIM, flow Euler, ...; SPEC §6).

#include <Eigen/Core>
#include <vector>

#include "tandem/core/action.hpp"
#include "tandem/core/random.hpp"

namespace tandem {

/// M particles, one per row, each a T_p x dim chunk flattened row-major in the sampler's own
/// (normalised) space.
using ParticleBatch = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A denoising sampler bound to one observation (encoded once). Steps run from tau = S down to 1;
/// every call works on the whole batch, so a network evaluates all particles at once.
class Sampler {
 public:
  virtual ~Sampler() = default;

  /// S, the number of denoising steps.
  [[nodiscard]] virtual int steps() const = 0;
  /// T_p, the chunk length.
  [[nodiscard]] virtual int horizon() const = 0;
  /// Which action dimensions the produced chunks hold as deltas.
  [[nodiscard]] virtual ActionMask mask() const = 0;

  /// M particles x^(S) drawn from the prior with `rng`.
  [[nodiscard]] virtual ParticleBatch prior(int particles, Rng& rng) = 0;
  /// The model output (epsilon, velocity, ...) for particles at step tau, one row per particle.
  [[nodiscard]] virtual ParticleBatch predict(const ParticleBatch& x, int tau) = 0;
  /// The predicted clean chunks x^ (action space, the mask's deltas) for particles at step tau.
  [[nodiscard]] virtual std::vector<ActionChunk> clean(const ParticleBatch& x,
                                                       const ParticleBatch& prediction,
                                                       int tau) = 0;
  /// One denoising step tau -> tau - 1, in place; may draw noise from `rng`.
  virtual void step(ParticleBatch& x, const ParticleBatch& prediction, int tau, Rng& rng) = 0;
  /// Fully denoised particles x^(0) as action chunks.
  [[nodiscard]] virtual std::vector<ActionChunk> decode(const ParticleBatch& x) = 0;

  // Guidance (Real-Time Chunking inpaints through the predicted clean sample). A sampler that
  // cannot be guided keeps these defaults, which throw ConfigError.

  /// The predicted clean particles x^ at step tau, in the sampler's normalised space.
  [[nodiscard]] virtual ParticleBatch clean_normalized(const ParticleBatch& x,
                                                       const ParticleBatch& prediction, int tau);
  /// The model output whose x^ at step tau is moved by `shift` (normalised space).
  [[nodiscard]] virtual ParticleBatch shift_clean(const ParticleBatch& prediction,
                                                  const ParticleBatch& shift, int tau);
  /// An action chunk (the mask's action space, T_p rows) as a normalised particle row.
  [[nodiscard]] virtual Eigen::RowVectorXd encode(const ActionChunk& chunk);
};

/// Standard normal particles: `particles` rows of `width` values drawn row by row from `rng`;
/// throws ConfigError for fewer than one particle.
[[nodiscard]] ParticleBatch gaussian_particles(int particles, int width, Rng& rng);

/// The base policy: one particle from the prior, S plain steps, decoded. This is what the
/// unsteered policy commands and what steering returns outside the active basin.
[[nodiscard]] ActionChunk sample_base(Sampler& sampler, Rng& rng);

/// `count` independent samples of the base policy, denoised as one batch (no resampling);
/// sample_batch(sampler, 1, rng) equals sample_base(sampler, rng).
[[nodiscard]] std::vector<ActionChunk> sample_batch(Sampler& sampler, int count, Rng& rng);

}  // namespace tandem
