#pragma once
// The data-budget study (paper Sec. 5): policies trained on more or fewer demonstrations of one
// task (Radio in the paper), rollouts with a held-out person; mistakes and failures split into
// hand-over and manipulation.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/sim/env.hpp"
#include "tandem/study/study_trials.hpp"

namespace tandem {

/// The study's policies and sizes.
struct DataBudgetConfig {
  std::vector<std::filesystem::path> policies;  ///< one per budget, all trained on one task
  std::filesystem::path basins;                 ///< for a steered condition
  std::string condition = "speed";
  int episodes = 5;  ///< rollouts per policy
  int t_exec = 8;
  double speed = 1.5;
  double duration_s = 0.0;  ///< 0: the task's time limit
  std::string profile = "held-out-1";
  std::string population;  ///< non-empty: trial k meets person k of it in every cell (not profile)
  std::uint64_t seed = 0;  ///< rollout k of every policy uses seed + k
  int particles = 16;
  double latency_ms = 0.0;  ///< simulated inference latency (async execution)
  int jobs = 1;
  Shard shard;  ///< the rollouts (in (policy, episode) order) this process runs
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One rollout: a row of rollouts.csv.
struct BudgetRollout {
  int demos = 0;  ///< demonstrations the policy was trained on (train + valid)
  std::string task;
  int episode = 0;
  std::uint64_t seed = 0;
  sim::EpisodeStats stats;  ///< with mistakes and failures split by hand-over (SPEC §8)
};

/// Runs this shard's rollouts on config.jobs threads, in (policy, episode) order; throws
/// ConfigError when the policies were trained on different tasks.
[[nodiscard]] std::vector<BudgetRollout> run_data_budget_study(
    const DataBudgetConfig& config, const std::function<void(int, int)>& progress = {});

/// Writes rollouts.csv, summary.md (mean (SD) per budget), errors.svg, progress.svg and
/// index.html into `dir`.
void write_data_budget_report(const std::filesystem::path& dir,
                              const std::vector<BudgetRollout>& rollouts);

/// Reads a data-budget rollouts.csv back (to merge shards); throws DataError naming the line.
[[nodiscard]] std::vector<BudgetRollout> read_budget_rollouts(const std::filesystem::path& file);

}  // namespace tandem
