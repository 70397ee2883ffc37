#pragma once
// Bidirectional Decoding (Liu et al. 2024): of N sampled chunks, the one coherent with the
// previous plan (backward) and close to the other good samples yet far from a weaker policy's
// (forward contrast) (docs/transitions.md).

#include <span>
#include <vector>

#include "tandem/core/action.hpp"

namespace tandem {

/// BID settings; defaults are the authors' eval_bid.sh.
struct BidConfig {
  int samples = 15;    ///< N, from the policy and from the weak policy each
  int modes = 3;       ///< num_mode: M = N / modes samples of each are kept
  double decay = 0.5;  ///< rho of the backward weights rho^i
  /// c of the basin criterion c (r_max - r), in the distances' unit (m) per unit of reward; a
  /// reward 0.1 below the best costs 0.1 c = 10 cm, more than the coherence terms' few cm, so in
  /// the basin the reward decides and BID's terms break ties (docs/transitions.md)
  double basin_weight = 1.0;
  /// Throws ConfigError naming the field unless samples >= 1, 1 <= modes <= samples,
  /// 0 < decay <= 1 and basin_weight >= 0 is finite.
  void validate() const;
};

/// Why BID chose a sample.
struct BidChoice {
  int chosen = 0;                ///< index into the strong samples
  std::vector<double> backward;  ///< L_B per strong sample (0 without a prior)
  std::vector<int> kept;         ///< the strong samples kept by L_B, best first
  std::vector<double> loss;      ///< L_B + positive - negative (+ basin), per kept sample
};

/// The per-step L2 distance of two chunks (all 8 dimensions), averaged over their common steps.
[[nodiscard]] double chunk_distance(const ActionChunk& a, const ActionChunk& b);

/// Chooses among `strong` samples (absolute targets, one observation). `prior`: the previous
/// plan for the same steps (row i with row i), L_B(a) = sum_i w_i ||a_i - P_i||, w_i = rho^i /
/// sum rho^j over the common rows; empty: no backward term and every sample kept. Of the M
/// lowest-L_B strong and weak samples, the chosen one minimises L_B + positive - negative:
/// positive = mean distance to its M/2 nearest other kept strong samples, negative = mean of its
/// M/2 smallest distances to the kept weak samples (0 without `weak`). `basin_reward`: the basin
/// reward r of each strong sample (FK steering's); when given, each kept sample's loss gains
/// basin_weight (r_max - r), r_max the best kept reward (0 for all outside the basin). Throws
/// ConfigError for an invalid config, no strong samples or a reward count other than theirs.
[[nodiscard]] BidChoice bid_select(const std::vector<ActionChunk>& strong,
                                   const std::vector<ActionChunk>& weak, const ActionChunk& prior,
                                   const BidConfig& config,
                                   std::span<const double> basin_reward = {});

}  // namespace tandem
