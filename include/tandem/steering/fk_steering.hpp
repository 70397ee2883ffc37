#pragma once
// Feynman-Kac steering of a denoising sampler toward chunks that stay in the basin, with the
// basin pull (paper Sec. 5 and App. C, SPEC §5-§6).

#include <span>
#include <vector>

#include "tandem/steering/basins.hpp"
#include "tandem/steering/reward.hpp"
#include "tandem/steering/sampler.hpp"

namespace tandem {

/// Steering settings; defaults are the paper's Table 4 and its every-step resampling.
struct SteeringConfig {
  bool steer = true;        ///< FK resampling over M particles (off: one base sample)
  bool pull = true;         ///< basin pull on the commanded chunk
  int particles = 16;       ///< M
  double lambda = 2.0;      ///< inverse temperature of the tilt exp(lambda r)
  RewardConfig reward;      ///< k and s
  double p = 0.05;          ///< pull exponent, in [0, 1]
  int resample_every = 1;   ///< resample at every n-th step (the potentials still telescope)
  double ess_fraction = 0;  ///< 0: always resample; else only when ESS < ess_fraction * M
  /// Outside the basin, return the base policy's one-particle sample (exactly what the unsteered
  /// policy does, and M times cheaper). Off: run the M-particle path there too, where uniform
  /// weights make it equal in distribution; for ablations and tests.
  bool base_outside_basin = true;

  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// What one steered sampling call chose, and why.
struct SteeringResult {
  ActionChunk chunk;         ///< the commanded chunk (mask's action space), pulled if enabled
  int active_basin = -1;     ///< j
  RewardTerms chosen;        ///< reward terms of the chosen particle, before the pull
  double pull_weight = 0.0;  ///< w_pull applied (0 when the pull is off)
  int chosen_particle = 0;   ///< l*, index among the final particles
  int resamplings = 0;       ///< resampling steps performed
  std::vector<RewardTerms> final_terms;       ///< per final particle
  std::vector<ActionChunk> final_chunks;      ///< the final particles (or candidates), unpulled
  std::vector<double> lineage_log_potential;  ///< sum of log G_tau along each final lineage
};

/// Normalised weights from log weights: NaN -> weight 0, all zero -> uniform.
[[nodiscard]] std::vector<double> normalized_weights(std::span<const double> log_weights);
/// Multinomial resampling: `count` ancestor indices drawn with replacement with `rng`.
[[nodiscard]] std::vector<int> multinomial_resample(std::span<const double> weights, int count,
                                                    Rng& rng);

/// Basin steering over any Sampler:
///
///   FkSteering steering(Basins::load("basins.json"), SteeringConfig{});
///   SteeringResult r = steering.sample(sampler, observed_state, rng);
class FkSteering {
 public:
  /// Throws ConfigError when the config is invalid or the basin set is empty.
  FkSteering(Basins basins, const SteeringConfig& config);

  /// One chunk for the observation the sampler is bound to, the robot being at `current`.
  /// Outside the active basin (r_curr = 0) this is exactly sample_base(sampler, rng) (unless
  /// config().base_outside_basin is off). Throws DataError when `current`'s position is not
  /// finite.
  [[nodiscard]] SteeringResult sample(Sampler& sampler, const RobotState& current, Rng& rng) const;

  /// Best-of-N: of chunks sampled elsewhere (e.g. by a policy behind another server), the one
  /// with the highest reward r, pulled as sample() pulls (the weight from all the candidates'
  /// terms). For a sampler tandem cannot drive, where FK resampling is impossible. Throws
  /// ConfigError for no candidates, DataError as sample() does.
  [[nodiscard]] SteeringResult best_of(const std::vector<ActionChunk>& candidates,
                                       const ActionMask& mask, const RobotState& current) const;

  /// The candidates' reward terms against the active basin of `current` (active_basin and
  /// final_terms; nothing chosen yet), for choosers other than best-of-N such as BID's basin
  /// criterion. Throws ConfigError for no candidates, DataError as sample() does.
  [[nodiscard]] SteeringResult score_candidates(const std::vector<ActionChunk>& candidates,
                                                const ActionMask& mask,
                                                const RobotState& current) const;
  /// Commits candidate `index` of `scored` (from score_candidates, which keeps the candidates in
  /// final_chunks): its chunk and terms, pulled as sample() pulls. Throws ConfigError for an
  /// index out of range.
  [[nodiscard]] SteeringResult choose(SteeringResult scored, int index, const ActionMask& mask,
                                      const RobotState& current) const;

  /// The reward the steering uses.
  [[nodiscard]] const BasinReward& reward() const { return reward_; }
  /// The settings in force.
  [[nodiscard]] const SteeringConfig& config() const { return config_; }

 private:
  [[nodiscard]] std::vector<RewardTerms> score(const std::vector<ActionChunk>& chunks,
                                               const ActionMask& mask, const RobotState& current,
                                               int j) const;
  void finish(SteeringResult& result, const ActionMask& mask, const RobotState& current) const;

  BasinReward reward_;
  SteeringConfig config_;
};

}  // namespace tandem
