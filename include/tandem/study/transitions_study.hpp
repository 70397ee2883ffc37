#pragma once
// The chunk-transition benchmark: every strategy (alignment, ACT's temporal ensembling, LeRobot's
// aggregates, RTC, BID, state roll-forward), with and without FK steering and pull, on the same
// idle trials and Mini-Chair task episodes (paired seeds) at several inference latencies.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/runtime/transition.hpp"
#include "tandem/study/study_trials.hpp"

namespace tandem {

/// A study cell's strategy: "<strategy>[+steer][+pull]", e.g. "rtc+steer+pull".
struct TransitionCell {
  TransitionStrategy strategy;
  bool steer = false;
  bool pull = false;
};

/// Parses a cell name; throws ConfigError naming the strategies otherwise.
[[nodiscard]] TransitionCell parse_transition_cell(const std::string& name);

/// The study's grid, sizes and inputs.
struct TransitionsConfig {
  std::filesystem::path policy;       ///< run directory or checkpoint (Mini-Chair)
  std::filesystem::path basins;       ///< for +steer / +pull cells
  std::filesystem::path weak_policy;  ///< BID's weaker policy (an early checkpoint); optional
  std::vector<std::string> strategies{
      "align", "align+steer+pull", "plain", "ensemble",       "aggregate",
      "rtc",   "rtc+steer+pull",   "bid",   "bid+steer+pull", "roll-forward"};
  std::vector<double> latency_ms{0, 100, 300};
  int idle_trials = 4;             ///< idle trials per cell (false commitments, drift)
  double duration_s = 120.0;       ///< simulated seconds per idle trial
  int task_trials = 4;             ///< Mini-Chair task episodes per cell
  double task_time_limit_s = 0.0;  ///< 0: the task's
  int t_exec = 8;
  double speed = 1.5;
  std::string profile = "train-1";
  std::string population;  ///< non-empty: trial k meets person k of it (not profile)
  std::uint64_t seed = 0;  ///< trial k of every cell uses seed + k
  int particles = 16;
  int jobs = 1;
  Shard shard;
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One trial: a row of trials.csv.
struct TransitionTrialResult {
  std::string kind;  ///< "idle" or "task"
  std::string strategy;
  double latency_ms = 0.0;
  int trial = 0;
  std::uint64_t seed = 0;
  double drift_m = 0.0;  ///< path length of the tool centre point
  int false_commitments = 0;
  int false_starts = 0;
  double jerk = 0.0;  ///< mean ||d^3 x / dt^3|| of the executed commands (m/s^3)
  bool completed = false;
  double time_s = 0.0;  ///< simulated seconds (to completion, or the limit)
  int failures = 0;
  int handover_collisions = 0;
  int chunks = 0;  ///< policy calls
};

/// This shard's trials in the grid's order (kind, strategy, latency, trial), not yet run.
[[nodiscard]] std::vector<TransitionTrialResult> transitions_trials(const TransitionsConfig& c);

/// Runs this shard's trials; `progress` sees (done, total) after each trial.
[[nodiscard]] std::vector<TransitionTrialResult> run_transitions_study(
    const TransitionsConfig& config, const std::function<void(int, int)>& progress = {});

/// Reads a transitions trials.csv; throws DataError naming the file and line.
[[nodiscard]] std::vector<TransitionTrialResult> read_transition_trials(
    const std::filesystem::path& file);

/// Writes trials.csv, summary.md, index.html and the plots (false commitments, drift, jerk,
/// task time per strategy and latency) into `dir`, atomically; rows are sorted into the grid's
/// order first so merged shards write the same files.
void write_transitions_report(const std::filesystem::path& dir,
                              std::vector<TransitionTrialResult> trials);

}  // namespace tandem
