#include "tandem/steering/bid.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "tandem/core/error.hpp"

namespace tandem {

void BidConfig::validate() const {
  if (samples < 1) throw ConfigError(fmt::format("bid.samples (N) must be >= 1, got {}", samples));
  if (modes < 1 || modes > samples) {
    throw ConfigError(
        fmt::format("bid.modes must be in 1..samples = 1..{}, got {}", samples, modes));
  }
  if (!(decay > 0.0 && decay <= 1.0))
    throw ConfigError(fmt::format("bid.decay (rho) must be in (0, 1], got {}", decay));
  if (!(std::isfinite(basin_weight) && basin_weight >= 0.0)) {
    throw ConfigError(
        fmt::format("bid.basin_weight must be finite and >= 0, got {}", basin_weight));
  }
}

double chunk_distance(const ActionChunk& a, const ActionChunk& b) {
  const Eigen::Index rows = std::min(a.rows(), b.rows());
  if (rows == 0) return 0.0;
  double sum = 0.0;
  for (Eigen::Index i = 0; i < rows; ++i) sum += (a.row(i) - b.row(i)).norm();
  return sum / static_cast<double>(rows);
}

namespace {

double backward_loss(const ActionChunk& a, const ActionChunk& prior, double decay) {
  const Eigen::Index rows = std::min(a.rows(), prior.rows());
  double loss = 0.0, total = 0.0, w = 1.0;
  for (Eigen::Index i = 0; i < rows; ++i, w *= decay) {
    loss += w * (a.row(i) - prior.row(i)).norm();
    total += w;
  }
  return total > 0.0 ? loss / total : 0.0;
}

// the `count` lowest backward losses' indices, best first (stable for ties)
std::vector<int> lowest(const std::vector<double>& losses, std::size_t count) {
  std::vector<int> order(losses.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return losses[a] < losses[b]; });
  order.resize(std::min(count, order.size()));
  return order;
}

// mean of the `count` smallest values (0 when count is 0)
double mean_smallest(std::vector<double> values, std::size_t count) {
  count = std::min(count, values.size());
  if (count == 0) return 0.0;
  std::partial_sort(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(count),
                    values.end());
  return std::accumulate(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(count), 0.0) /
         static_cast<double>(count);
}

}  // namespace

BidChoice bid_select(const std::vector<ActionChunk>& strong, const std::vector<ActionChunk>& weak,
                     const ActionChunk& prior, const BidConfig& config,
                     std::span<const double> basin_reward) {
  config.validate();
  if (strong.empty()) throw ConfigError("BID: no samples to choose from");
  if (!basin_reward.empty() && basin_reward.size() != strong.size()) {
    throw ConfigError(
        fmt::format("BID: {} basin rewards for {} samples", basin_reward.size(), strong.size()));
  }
  BidChoice out;
  const bool has_prior = prior.rows() > 0;
  const std::size_t keep =
      has_prior ? std::max<std::size_t>(1, strong.size() / config.modes) : strong.size();
  const auto losses = [&](const std::vector<ActionChunk>& samples) {
    std::vector<double> l;
    for (const ActionChunk& a : samples)
      l.push_back(has_prior ? backward_loss(a, prior, config.decay) : 0.0);
    return l;
  };
  out.backward = losses(strong);
  out.kept = lowest(out.backward, keep);
  const std::vector<int> weak_kept = lowest(losses(weak), keep);
  const std::size_t neighbours = keep / 2;
  double best_reward = 0.0;
  if (!basin_reward.empty()) {
    for (int k : out.kept)
      best_reward = std::max(best_reward, basin_reward[static_cast<std::size_t>(k)]);
  }
  double best = 0.0;
  for (std::size_t k = 0; k < out.kept.size(); ++k) {
    const ActionChunk& a = strong[static_cast<std::size_t>(out.kept[k])];
    std::vector<double> to_strong, to_weak;
    for (std::size_t j = 0; j < out.kept.size(); ++j) {
      if (j != k)
        to_strong.push_back(chunk_distance(a, strong[static_cast<std::size_t>(out.kept[j])]));
    }
    for (int j : weak_kept) to_weak.push_back(chunk_distance(a, weak[static_cast<std::size_t>(j)]));
    const auto index = static_cast<std::size_t>(out.kept[k]);
    double loss = out.backward[index] + mean_smallest(to_strong, neighbours) -
                  mean_smallest(to_weak, neighbours);
    if (!basin_reward.empty()) loss += config.basin_weight * (best_reward - basin_reward[index]);
    out.loss.push_back(loss);
    if (k == 0 || loss < best) {
      best = loss;
      out.chosen = out.kept[k];
    }
  }
  return out;
}

}  // namespace tandem
