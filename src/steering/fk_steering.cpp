#include "tandem/steering/fk_steering.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "tandem/core/error.hpp"
#include "tandem/steering/basin_pull.hpp"

namespace tandem {

void SteeringConfig::validate() const {
  reward.validate();
  if (particles < 1) {
    throw ConfigError(fmt::format("steering.particles (M) must be >= 1, got {}", particles));
  }
  if (!std::isfinite(lambda) || lambda < 0.0) {
    throw ConfigError(fmt::format("steering.lambda must be finite and >= 0, got {}", lambda));
  }
  if (!(p >= 0.0 && p <= 1.0)) {
    throw ConfigError(fmt::format("steering.p must be in [0, 1], got {}", p));
  }
  if (resample_every < 1) {
    throw ConfigError(fmt::format("steering.resample_every must be >= 1, got {}", resample_every));
  }
  if (!(ess_fraction >= 0.0 && ess_fraction <= 1.0)) {
    throw ConfigError(fmt::format("steering.ess_fraction must be in [0, 1], got {}", ess_fraction));
  }
}

std::vector<double> normalized_weights(std::span<const double> log_weights) {
  double top = -std::numeric_limits<double>::infinity();
  for (double lw : log_weights) {
    if (lw > top) top = lw;  // NaN never wins
  }
  std::vector<double> w(log_weights.size(), 0.0);
  double total = 0.0;
  if (std::isfinite(top)) {
    for (std::size_t i = 0; i < w.size(); ++i) {
      const double v = std::exp(log_weights[i] - top);
      w[i] = std::isfinite(v) ? v : 0.0;
      total += w[i];
    }
  }
  if (!(total > 0.0)) {
    std::fill(w.begin(), w.end(), 1.0 / static_cast<double>(w.size()));
    return w;
  }
  for (double& v : w) v /= total;
  return w;
}

std::vector<int> multinomial_resample(std::span<const double> weights, int count, Rng& rng) {
  std::vector<double> cumulative(weights.size());
  double running = 0.0;
  for (std::size_t i = 0; i < weights.size(); ++i) {
    running += weights[i];
    cumulative[i] = running;
  }
  std::vector<int> ancestors(static_cast<std::size_t>(count));
  for (int& a : ancestors) {
    const double u = rng.uniform() * running;
    const auto it = std::upper_bound(cumulative.begin(), cumulative.end(), u);
    a = static_cast<int>(std::min<std::ptrdiff_t>(it - cumulative.begin(),
                                                  static_cast<std::ptrdiff_t>(weights.size()) - 1));
  }
  return ancestors;
}

FkSteering::FkSteering(Basins basins, const SteeringConfig& config)
    : reward_(std::move(basins), config.reward), config_(config) {
  config_.validate();
}

std::vector<RewardTerms> FkSteering::score(const std::vector<ActionChunk>& chunks,
                                           const ActionMask& mask, const RobotState& current,
                                           int j) const {
  std::vector<RewardTerms> terms;
  terms.reserve(chunks.size());
  for (const ActionChunk& chunk : chunks) {
    const Eigen::Vector3d end =
        absolute_position(chunk, static_cast<int>(chunk.rows()) - 1, mask, current);
    terms.push_back(reward_.evaluate(end, current.pose.position, j));
  }
  return terms;
}

void FkSteering::finish(SteeringResult& result, const ActionMask& mask,
                        const RobotState& current) const {
  result.chosen = result.final_terms[static_cast<std::size_t>(result.chosen_particle)];
  if (!config_.pull) return;
  result.pull_weight = pull_weight(result.final_terms, config_.p);
  result.chunk = apply_pull(result.chunk, mask, current,
                            reward_.basins().at(result.active_basin).center, result.pull_weight);
}

namespace {

void require_finite(const RobotState& current) {
  if (!current.pose.position.allFinite()) {
    throw DataError(
        "steering: the current end-effector position is not finite; the executor holds the last "
        "safe command until a finite observation arrives");
  }
}

}  // namespace

SteeringResult FkSteering::score_candidates(const std::vector<ActionChunk>& candidates,
                                            const ActionMask& mask,
                                            const RobotState& current) const {
  if (candidates.empty()) throw ConfigError("steering: no candidate chunks to choose from");
  require_finite(current);
  SteeringResult result;
  result.active_basin = reward_.basins().nearest(current.pose.position);
  result.final_terms = score(candidates, mask, current, result.active_basin);
  result.final_chunks = candidates;
  return result;
}

SteeringResult FkSteering::choose(SteeringResult scored, int index, const ActionMask& mask,
                                  const RobotState& current) const {
  if (index < 0 || static_cast<std::size_t>(index) >= scored.final_chunks.size()) {
    throw ConfigError(
        fmt::format("steering: candidate {} of {} scored", index, scored.final_chunks.size()));
  }
  scored.chosen_particle = index;
  scored.chunk = scored.final_chunks[static_cast<std::size_t>(index)];
  finish(scored, mask, current);
  return scored;
}

SteeringResult FkSteering::best_of(const std::vector<ActionChunk>& candidates,
                                   const ActionMask& mask, const RobotState& current) const {
  SteeringResult scored = score_candidates(candidates, mask, current);
  int best = 0;
  for (std::size_t i = 1; i < candidates.size(); ++i) {  // ties: the first
    if (scored.final_terms[i].total() > scored.final_terms[static_cast<std::size_t>(best)].total())
      best = static_cast<int>(i);
  }
  return choose(std::move(scored), best, mask, current);
}

SteeringResult FkSteering::sample(Sampler& sampler, const RobotState& current, Rng& rng) const {
  require_finite(current);
  SteeringResult result;
  const ActionMask mask = sampler.mask();
  const int j = reward_.basins().nearest(current.pose.position);
  result.active_basin = j;

  // outside the basin every reward is 0: uniform resampling of i.i.d. particles then any pick is
  // distributed as one base sample, so take exactly that
  const bool outside = reward_.phi(current.pose.position, j) == 0.0;
  if (!config_.steer || (outside && config_.base_outside_basin)) {
    result.chunk = sample_base(sampler, rng);
    result.final_chunks = {result.chunk};
    result.final_terms = score(result.final_chunks, mask, current, j);
    finish(result, mask, current);
    return result;
  }

  const int m = config_.particles;
  const int steps = sampler.steps();
  const auto count = static_cast<std::size_t>(m);
  ParticleBatch x = sampler.prior(m, rng);
  std::vector<double> previous(count, 0.0);  // r(x^_{tau+1}), 0 before the first step
  std::vector<double> log_weight(count, 0.0);
  std::vector<double> lineage(count, 0.0);
  for (int tau = steps; tau >= 1; --tau) {
    ParticleBatch prediction = sampler.predict(x, tau);
    const std::vector<RewardTerms> terms =
        score(sampler.clean(x, prediction, tau), mask, current, j);
    for (std::size_t l = 0; l < count; ++l) {
      // log G_tau = lambda (r(x^_tau) - r(x^_{tau+1}))
      const double log_g = config_.lambda * (terms[l].total() - previous[l]);
      log_weight[l] += log_g;
      lineage[l] += log_g;
      previous[l] = terms[l].total();
    }
    if ((steps - tau) % config_.resample_every == 0) {
      const std::vector<double> w = normalized_weights(log_weight);
      double sum_sq = 0.0;
      for (double v : w) sum_sq += v * v;
      const double ess = 1.0 / sum_sq;
      if (config_.ess_fraction == 0.0 || ess < config_.ess_fraction * m) {
        const std::vector<int> ancestors = multinomial_resample(w, m, rng);
        ParticleBatch x_new(x.rows(), x.cols());
        ParticleBatch prediction_new(prediction.rows(), prediction.cols());
        std::vector<double> previous_new(count);
        std::vector<double> lineage_new(count);
        for (std::size_t l = 0; l < count; ++l) {
          const auto a = static_cast<std::size_t>(ancestors[l]);
          x_new.row(static_cast<Eigen::Index>(l)) = x.row(static_cast<Eigen::Index>(a));
          prediction_new.row(static_cast<Eigen::Index>(l)) =
              prediction.row(static_cast<Eigen::Index>(a));
          previous_new[l] = previous[a];
          lineage_new[l] = lineage[a];
        }
        x = std::move(x_new);
        prediction = std::move(prediction_new);
        previous = std::move(previous_new);
        lineage = std::move(lineage_new);
        std::fill(log_weight.begin(), log_weight.end(), 0.0);
        ++result.resamplings;
      }
    }
    sampler.step(x, prediction, tau, rng);
  }

  std::vector<ActionChunk> chunks = sampler.decode(x);
  result.final_terms = score(chunks, mask, current, j);
  double best = -1.0;
  for (std::size_t l = 0; l < count; ++l) {
    const double r = result.final_terms[l].total();
    lineage[l] += config_.lambda * (r - previous[l]);  // G_0 closes the telescoping product
    if (r > best) {
      best = r;
      result.chosen_particle = static_cast<int>(l);
    }
  }
  result.lineage_log_potential = std::move(lineage);
  result.chunk = chunks[static_cast<std::size_t>(result.chosen_particle)];
  result.final_chunks = std::move(chunks);
  finish(result, mask, current);
  return result;
}

}  // namespace tandem
