#include "tandem/policy/flow_sampler.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

FlowSampler::FlowSampler(int steps, Denoiser velocity, ChunkCodec codec)
    : steps_(steps), velocity_(std::move(velocity)), codec_(std::move(codec)) {
  if (steps_ < 1) throw ConfigError(fmt::format("flow.steps must be >= 1, got {}", steps_));
}

ParticleBatch FlowSampler::prior(int particles, Rng& rng) {
  return gaussian_particles(particles, codec_.width(), rng);
}

ParticleBatch FlowSampler::predict(const ParticleBatch& x, int tau) {
  return velocity_(x, time(tau));
}

std::vector<ActionChunk> FlowSampler::clean(const ParticleBatch& x, const ParticleBatch& prediction,
                                            int tau) {
  const ParticleBatch x0 = x - time(tau) * prediction;
  return decode(x0);
}

void FlowSampler::step(ParticleBatch& x, const ParticleBatch& prediction, int /*tau*/,
                       Rng& /*rng*/) {
  x -= prediction / static_cast<double>(steps_);
}

std::vector<ActionChunk> FlowSampler::decode(const ParticleBatch& x) {
  return codec_.decode_all(x);
}

ParticleBatch FlowSampler::clean_normalized(const ParticleBatch& x, const ParticleBatch& prediction,
                                            int tau) {
  return x - time(tau) * prediction;
}

ParticleBatch FlowSampler::shift_clean(const ParticleBatch& prediction, const ParticleBatch& shift,
                                       int tau) {
  return prediction - shift / time(tau);  // x^ = x - t v
}

Eigen::RowVectorXd FlowSampler::encode(const ActionChunk& chunk) { return codec_.encode(chunk); }

}  // namespace tandem
