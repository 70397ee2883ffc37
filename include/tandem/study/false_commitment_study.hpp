#pragma once
// The false-commitment study (paper Sec. 6): idle trials at the Mini-Chair pre-hand-over
// boundary, robot holding the screwdriver and the collaborator idle, over a grid of execution
// horizons T_a and steering conditions; waiting drift and false commitments per trial.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/study/study_trials.hpp"

namespace tandem {

/// The conditions, in the table's column order: every one runs at `speed`; "+pull" adds the
/// basin pull, "+steer" FK steering.
[[nodiscard]] const std::vector<std::string>& false_commitment_conditions();

/// The study's grid, sizes and inputs.
struct FalseCommitmentConfig {
  std::filesystem::path policy;  ///< run directory or checkpoint, or ws://host:port (a server)
  std::filesystem::path basins;  ///< basins JSON (for the steer and pull conditions)
  std::vector<int> t_exec{4, 8, 12, 16};
  std::vector<std::string> conditions = false_commitment_conditions();
  int trials = 8;             ///< idle trials per cell
  double duration_s = 300.0;  ///< simulated seconds per trial
  double speed = 1.5;         ///< execution rate / demonstration rate
  std::string profile = "train-1";
  std::string population;   ///< non-empty: trial k meets person k of it in every cell (not profile)
  std::uint64_t seed = 0;   ///< trial k of every cell uses seed + k (paired across cells)
  int particles = 16;       ///< M for steering
  double latency_ms = 0.0;  ///< simulated inference latency (async execution)
  int jobs = 1;             ///< trials run in parallel
  Shard shard;              ///< the trials of the grid this process runs
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One idle trial: a row of trials.csv.
struct IdleTrialResult {
  std::string condition;
  int t_exec = 0;
  int trial = 0;
  std::uint64_t seed = 0;
  double drift_m = 0.0;  ///< waiting drift: path length of the tool centre point (SPEC §8)
  int false_commitments = 0;
  int false_starts = 0;
};

/// This shard's trials in the grid's order (condition, T_a, trial), seeded and not yet run.
[[nodiscard]] std::vector<IdleTrialResult> false_commitment_trials(
    const FalseCommitmentConfig& config);

/// Runs this shard's trials on config.jobs threads, in the grid's order (condition, T_a, trial);
/// `progress` (optional) sees (done, total) after each trial. Throws what a trial throws.
[[nodiscard]] std::vector<IdleTrialResult> run_false_commitment_study(
    const FalseCommitmentConfig& config, const std::function<void(int, int)>& progress = {});

/// The header of trials.csv.
[[nodiscard]] const char* trials_csv_header();

/// Reads a trials.csv; throws DataError naming the file and line.
[[nodiscard]] std::vector<IdleTrialResult> read_trials_csv(const std::filesystem::path& file);

/// Writes trials.csv, summary.md (mean (SD) of drift and false commitments per T_a and
/// condition, the paper's table layout), drift.svg, false_commitments.svg and index.html into
/// `dir`, every file atomically. Trials are sorted into the grid's order first, so a merged set
/// of shards writes the same files as one run.
void write_false_commitment_report(const std::filesystem::path& dir,
                                   std::vector<IdleTrialResult> trials);

}  // namespace tandem
