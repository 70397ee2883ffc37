#pragma once
// The model and speed-up study (paper Sec. 5, Table 1): each policy (DiT or flow, trained on one
// task) at the demonstration rate and sped up, rollouts with a held-out person on its own task.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/sim/env.hpp"
#include "tandem/study/study_trials.hpp"

namespace tandem {

/// The study's policies, conditions and sizes.
struct ModelsSpeedConfig {
  std::vector<std::filesystem::path> policies;  ///< one per task x family; each names its task
  std::filesystem::path basins;                 ///< for a steered condition
  std::vector<std::string> conditions{"base", "speed"};
  int episodes = 10;  ///< rollouts per policy and condition
  int t_exec = 8;
  double speed = 1.5;
  double duration_s = 0.0;  ///< 0: the task's time limit
  std::string profile = "held-out-1";
  std::string population;  ///< non-empty: trial k meets person k of it in every cell (not profile)
  std::uint64_t seed = 0;  ///< rollout k of every cell uses seed + k
  int particles = 16;
  double latency_ms = 0.0;  ///< simulated inference latency (async execution)
  int jobs = 1;
  Shard shard;  ///< the rollouts (in (policy, condition, episode) order) this process runs
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One rollout: a row of rollouts.csv.
struct ModelRollout {
  std::string task;
  std::string family;  ///< dit or flow
  std::string condition;
  int episode = 0;
  std::uint64_t seed = 0;
  sim::EpisodeStats stats;  ///< progress, times, mistakes, failures, ... (SPEC §8)
};

/// Runs this shard's rollouts on config.jobs threads, in (policy, condition, episode) order.
[[nodiscard]] std::vector<ModelRollout> run_models_speed_study(
    const ModelsSpeedConfig& config, const std::function<void(int, int)>& progress = {});

/// Writes rollouts.csv, summary.md (Table 1's layout: mean (SD) per task, model and condition),
/// time.svg, progress.svg and index.html into `dir`.
void write_models_speed_report(const std::filesystem::path& dir,
                               const std::vector<ModelRollout>& rollouts);

/// Reads a models-speed rollouts.csv back (to merge shards); throws DataError naming the line.
[[nodiscard]] std::vector<ModelRollout> read_model_rollouts(const std::filesystem::path& file);

}  // namespace tandem
