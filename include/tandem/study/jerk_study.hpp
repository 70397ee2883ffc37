#pragma once
// The jerk study (paper Sec. 5): Mini-Chair hand-overs with a held-out person at each execution
// horizon T_a; the per-timestep jerk of the tool centre point (SPEC §8) as box plots and KDEs,
// and the same of the executed commands (the targets that left the executor, at its rate).

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/study/study_trials.hpp"

namespace tandem {

/// The study's grid, sizes and inputs.
struct JerkStudyConfig {
  std::filesystem::path policy;  ///< a Mini-Chair run directory or checkpoint
  std::filesystem::path basins;  ///< for a steered condition
  std::vector<int> t_exec{4, 8, 12, 16};
  std::string condition = "speed";  ///< see parse_condition
  int handovers = 10;               ///< per T_a
  double duration_s = 90.0;         ///< the most simulated seconds one hand-over may take
  double speed = 1.5;
  std::string profile = "held-out-1";
  std::string population;  ///< non-empty: trial k meets person k of it in every cell (not profile)
  std::uint64_t seed = 0;  ///< hand-over k of every T_a uses seed + k
  int particles = 16;
  /// Chunk alignment (Eq. 3); false measures the chunk switches it removes.
  bool align = true;
  double latency_ms = 0.0;  ///< simulated inference latency (async execution)
  int jobs = 1;
  Shard shard;  ///< the hand-overs (in (T_a, hand-over) order) this process runs
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One hand-over: the episode from its start to the first delivery (or the time limit).
struct HandoverJerk {
  int t_exec = 0;
  int handover = 0;
  std::uint64_t seed = 0;
  bool delivered = false;    ///< the item reached the person's hand within the limit
  double duration_s = 0.0;   ///< simulated seconds until then
  std::vector<double> time;  ///< t_i of the jerk samples
  std::vector<double> jerk;  ///< ||j_i|| (m/s^3) of the measured tool centre point
  /// t_i and ||j_i|| of the executed commands' positions: the executor's output before the
  /// arm's Cartesian tracker, one sample per executed action
  std::vector<double> executed_time;
  std::vector<double> executed_jerk;
};

/// Runs this shard's hand-overs on config.jobs threads, in (T_a, hand-over) order.
[[nodiscard]] std::vector<HandoverJerk> run_jerk_study(
    const JerkStudyConfig& config, const std::function<void(int, int)>& progress = {});

/// Writes handovers.csv (one row per hand-over), jerk.csv and executed_jerk.csv (every sample),
/// summary.md (median, mean, p90 per T_a of both), jerk_box.svg, jerk_kde.svg,
/// executed_jerk_box.svg and index.html into `dir`.
void write_jerk_report(const std::filesystem::path& dir, const std::vector<HandoverJerk>& results);

/// Reads the hand-overs back from a report folder's handovers.csv, jerk.csv and executed_jerk.csv
/// (to merge shards); throws DataError naming the file and line.
[[nodiscard]] std::vector<HandoverJerk> read_jerk_results(const std::filesystem::path& dir);

}  // namespace tandem
