#include "tandem/steering/mixture_flow_sampler.hpp"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "tandem/core/error.hpp"
#include "tandem/core/min_jerk.hpp"

namespace tandem {

namespace {
ActionChunk unflatten(const Eigen::Ref<const Eigen::RowVectorXd>& row, int horizon) {
  return Eigen::Map<const ActionChunk>(row.data(), horizon, kStateDim);
}
}  // namespace

MixtureFlowSampler::MixtureFlowSampler(std::vector<MixtureComponent> components,
                                       const ActionMask& mask, int steps)
    : components_(std::move(components)), mask_(mask), steps_(steps), horizon_(0) {
  if (components_.empty()) throw ConfigError("mixture sampler: expected at least one component");
  if (steps_ < 1)
    throw ConfigError(fmt::format("mixture sampler: steps must be >= 1, got {}", steps_));
  horizon_ = static_cast<int>(components_.front().mean.rows());
  for (std::size_t k = 0; k < components_.size(); ++k) {
    const MixtureComponent& c = components_[k];
    if (!(c.weight > 0.0) || !(c.stddev > 0.0) || c.mean.rows() != horizon_ || horizon_ == 0 ||
        !c.mean.allFinite()) {
      throw ConfigError(fmt::format(
          "mixture sampler: component {} needs weight > 0, stddev > 0 and a finite {} x {} mean", k,
          horizon_, kStateDim));
    }
    flat_means_.emplace_back(Eigen::Map<const Eigen::RowVectorXd>(c.mean.data(), c.mean.size()));
  }
}

MixtureFlowSampler MixtureFlowSampler::stay_or_move(double stay_weight, const Eigen::Vector3d& move,
                                                    double stddev, int horizon, int steps) {
  if (!(stay_weight > 0.0 && stay_weight < 1.0) || horizon < 1) {
    throw ConfigError(
        fmt::format("stay_or_move: stay_weight must be in (0, 1) and horizon >= 1, got {} and {}",
                    stay_weight, horizon));
  }
  ActionChunk stay = ActionChunk::Zero(horizon, kStateDim);
  stay.col(kQw).setOnes();
  stay.col(kGripper).setOnes();
  ActionChunk moving = stay;
  for (int h = 0; h < horizon; ++h) {
    moving.row(h).head<3>() = min_jerk(static_cast<double>(h + 1) / horizon) * move.transpose();
  }
  return MixtureFlowSampler({{stay_weight, stay, stddev}, {1.0 - stay_weight, moving, stddev}},
                            ActionMask::delta_position(), steps);
}

ParticleBatch MixtureFlowSampler::prior(int particles, Rng& rng) {
  return gaussian_particles(particles, horizon_ * kStateDim, rng);
}

ParticleBatch MixtureFlowSampler::predict(const ParticleBatch& x, int tau) {
  const double t = time(tau);
  const auto dim = static_cast<double>(x.cols());
  const std::size_t n_components = components_.size();
  ParticleBatch velocity(x.rows(), x.cols());
  std::vector<double> log_w(n_components);
  std::vector<Eigen::RowVectorXd> v_k(n_components);
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    double top = -std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < n_components; ++k) {
      const double var = components_[k].stddev * components_[k].stddev;
      // x_t | k ~ N((1 - t) mu, s2 I) with s2 = (1 - t)^2 var + t^2
      const double s2 = (1.0 - t) * (1.0 - t) * var + t * t;
      const Eigen::RowVectorXd r = x.row(i) - (1.0 - t) * flat_means_[k];
      log_w[k] =
          std::log(components_[k].weight) - 0.5 * dim * std::log(s2) - 0.5 * r.squaredNorm() / s2;
      top = std::max(top, log_w[k]);
      const Eigen::RowVectorXd expected_a = flat_means_[k] + ((1.0 - t) * var / s2) * r;
      const Eigen::RowVectorXd expected_eps = (t / s2) * r;
      v_k[k] = expected_eps - expected_a;
    }
    double total = 0.0;
    for (double& lw : log_w) {
      lw = std::exp(lw - top);
      total += lw;
    }
    velocity.row(i).setZero();
    for (std::size_t k = 0; k < n_components; ++k) velocity.row(i) += (log_w[k] / total) * v_k[k];
  }
  return velocity;
}

std::vector<ActionChunk> MixtureFlowSampler::clean(const ParticleBatch& x,
                                                   const ParticleBatch& prediction, int tau) {
  const ParticleBatch x_hat = x - time(tau) * prediction;
  return decode(x_hat);
}

void MixtureFlowSampler::step(ParticleBatch& x, const ParticleBatch& prediction, int /*tau*/,
                              Rng& /*rng*/) {
  x -= prediction / static_cast<double>(steps_);  // Euler with dt = -1 / S
}

std::vector<ActionChunk> MixtureFlowSampler::decode(const ParticleBatch& x) {
  std::vector<ActionChunk> chunks;
  chunks.reserve(static_cast<std::size_t>(x.rows()));
  for (Eigen::Index i = 0; i < x.rows(); ++i) chunks.push_back(unflatten(x.row(i), horizon_));
  return chunks;
}

int MixtureFlowSampler::nearest_component(const ActionChunk& chunk) const {
  int best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < components_.size(); ++k) {
    const double d = (chunk - components_[k].mean).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(k);
    }
  }
  return best;
}

}  // namespace tandem
