#include "tandem/steering/sampler.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

ParticleBatch gaussian_particles(int particles, int width, Rng& rng) {
  if (particles < 1) throw ConfigError(fmt::format("particles must be >= 1, got {}", particles));
  ParticleBatch x(particles, width);
  for (Eigen::Index r = 0; r < x.rows(); ++r)
    for (Eigen::Index c = 0; c < x.cols(); ++c) x(r, c) = rng.normal();
  return x;
}

std::vector<ActionChunk> sample_batch(Sampler& sampler, int count, Rng& rng) {
  ParticleBatch x = sampler.prior(count, rng);
  for (int tau = sampler.steps(); tau >= 1; --tau) {
    const ParticleBatch prediction = sampler.predict(x, tau);
    sampler.step(x, prediction, tau, rng);
  }
  return sampler.decode(x);
}

ActionChunk sample_base(Sampler& sampler, Rng& rng) {
  return sample_batch(sampler, 1, rng).front();
}

namespace {
[[noreturn]] void not_guidable() {
  throw ConfigError("this sampler cannot be guided (RTC needs a DDIM or flow sampler)");
}
}  // namespace

ParticleBatch Sampler::clean_normalized(const ParticleBatch&, const ParticleBatch&, int) {
  not_guidable();
}
ParticleBatch Sampler::shift_clean(const ParticleBatch&, const ParticleBatch&, int) {
  not_guidable();
}
Eigen::RowVectorXd Sampler::encode(const ActionChunk&) { not_guidable(); }

}  // namespace tandem
