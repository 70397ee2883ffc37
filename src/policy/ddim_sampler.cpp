#include "tandem/policy/ddim_sampler.hpp"

#include <fmt/format.h>

#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem {

void DdimConfig::validate() const {
  if (train_steps < 1) {
    throw ConfigError(fmt::format("diffusion.train_steps must be >= 1, got {}", train_steps));
  }
  (void)ddim_timesteps(train_steps, inference_steps);
  if (!std::isfinite(eta) || eta < 0.0) {
    throw ConfigError(fmt::format("diffusion.eta must be >= 0, got {}", eta));
  }
}

DdimSampler::DdimSampler(const DdimConfig& config, Denoiser denoiser, ChunkCodec codec)
    : config_(config), denoiser_(std::move(denoiser)), codec_(std::move(codec)) {
  config_.validate();
  schedule_ = NoiseSchedule::squared_cosine(config_.train_steps);
  timesteps_ = ddim_timesteps(config_.train_steps, config_.inference_steps);
}

int DdimSampler::timestep(int tau) const {
  if (tau < 1 || tau > steps()) {
    throw ConfigError(fmt::format("DDIM step tau must be in 1..{}, got {}", steps(), tau));
  }
  return timesteps_[static_cast<std::size_t>(steps() - tau)];
}

ParticleBatch DdimSampler::prior(int particles, Rng& rng) {
  return gaussian_particles(particles, codec_.width(), rng);
}

ParticleBatch DdimSampler::predict(const ParticleBatch& x, int tau) {
  return denoiser_(x, timestep(tau));
}

ParticleBatch DdimSampler::predicted_clean(const ParticleBatch& x, const ParticleBatch& epsilon,
                                           int tau) const {
  const double abar = schedule_.alpha_bar(timestep(tau));
  ParticleBatch x0 = (x - std::sqrt(1.0 - abar) * epsilon) / std::sqrt(abar);
  for (Eigen::Index r = 0; r < x0.rows(); ++r) codec_.clip_row(x0.row(r));
  return x0;
}

std::vector<ActionChunk> DdimSampler::clean(const ParticleBatch& x, const ParticleBatch& prediction,
                                            int tau) {
  return codec_.decode_all(predicted_clean(x, prediction, tau));
}

void DdimSampler::step(ParticleBatch& x, const ParticleBatch& prediction, int tau, Rng& rng) {
  const int t = timestep(tau);
  const int t_prev = t - config_.train_steps / config_.inference_steps;
  const double abar = schedule_.alpha_bar(t);
  const double abar_prev = schedule_.alpha_bar(t_prev);
  const double variance = (1.0 - abar_prev) / (1.0 - abar) * (1.0 - abar / abar_prev);
  const double sigma = config_.eta * std::sqrt(variance);
  const ParticleBatch x0 = predicted_clean(x, prediction, tau);
  x = std::sqrt(abar_prev) * x0 +
      std::sqrt(std::max(0.0, 1.0 - abar_prev - sigma * sigma)) * prediction;
  if (sigma > 0.0) x += sigma * gaussian_particles(static_cast<int>(x.rows()), codec_.width(), rng);
}

std::vector<ActionChunk> DdimSampler::decode(const ParticleBatch& x) {
  return codec_.decode_all(x);
}

ParticleBatch DdimSampler::clean_normalized(const ParticleBatch& x, const ParticleBatch& prediction,
                                            int tau) {
  return predicted_clean(x, prediction, tau);
}

ParticleBatch DdimSampler::shift_clean(const ParticleBatch& prediction, const ParticleBatch& shift,
                                       int tau) {
  // x^ = (x - sqrt(1 - abar) eps) / sqrt(abar): moving x^ by s is eps - sqrt(abar / (1 - abar)) s
  const double abar = schedule_.alpha_bar(timestep(tau));
  return prediction - std::sqrt(abar / (1.0 - abar)) * shift;
}

Eigen::RowVectorXd DdimSampler::encode(const ActionChunk& chunk) { return codec_.encode(chunk); }

}  // namespace tandem
