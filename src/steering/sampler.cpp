#include "tandem/steering/sampler.hpp"

namespace tandem {

ActionChunk sample_base(Sampler& sampler, Rng& rng) {
  ParticleBatch x = sampler.prior(1, rng);
  for (int tau = sampler.steps(); tau >= 1; --tau) {
    const ParticleBatch prediction = sampler.predict(x, tau);
    sampler.step(x, prediction, tau, rng);
  }
  return sampler.decode(x).front();
}

}  // namespace tandem
