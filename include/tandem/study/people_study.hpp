#pragma once
// The people study (generalising to new people): policies trained on demonstrations of more or
// fewer people, or on more or fewer demonstrations, each rolled out with the same new people
// drawn from a population (paired: rollout k of every policy meets person k with seed + k);
// completion with Wilson intervals and exact McNemar tests against the first policy.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/sim/env.hpp"
#include "tandem/study/study_trials.hpp"

namespace tandem {

/// The study's policies and sizes.
struct PeopleStudyConfig {
  std::vector<std::filesystem::path> policies;  ///< one per training set, all on one task
  std::vector<std::string> labels;  ///< one per policy, e.g. "3 people"; empty: folder names
  std::filesystem::path basins;     ///< for a steered condition
  std::string condition = "base";
  int episodes = 20;  ///< rollouts per policy, each with a new person
  int t_exec = 8;
  double speed = 1.5;
  double duration_s = 0.0;                ///< 0: the task's time limit
  std::string profile = "held-out-1";     ///< unused: the study always draws from `population`
  std::string population = "new-inside";  ///< the new people (inside: `demonstrators` covers them)
  std::uint64_t seed = 0;                 ///< rollout k uses seed + k
  int particles = 16;
  double latency_ms = 0.0;  ///< simulated inference latency (async execution)
  int jobs = 1;
  Shard shard;  ///< the rollouts (in (policy, episode) order) this process runs
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One rollout: a row of rollouts.csv.
struct PeopleRollout {
  std::string policy;  ///< the policy's label
  std::string task;
  int episode = 0;
  std::uint64_t seed = 0;
  sim::CollaboratorProfile person;
  bool inside = false;  ///< the `demonstrators` population covers the person
  sim::EpisodeStats stats;
};

/// Runs this shard's rollouts on config.jobs threads, in (policy, episode) order; throws
/// ConfigError when the policies were trained on different tasks.
[[nodiscard]] std::vector<PeopleRollout> run_people_study(
    const PeopleStudyConfig& config, const std::function<void(int, int)>& progress = {});

/// Writes rollouts.csv, summary.md (per policy: completion with its 95 % Wilson interval,
/// progress, mistakes, failures, hand-over collisions; exact McNemar p of completion and paired
/// t-test p of progress and collisions against the first policy), completion.svg, errors.svg,
/// people-<i>.svg (completion over hand height and speed per policy) and index.html into `dir`.
void write_people_study_report(const std::filesystem::path& dir,
                               const std::vector<PeopleRollout>& rollouts);

/// Reads a people-study rollouts.csv back (to merge shards); throws DataError naming the line.
[[nodiscard]] std::vector<PeopleRollout> read_people_rollouts(const std::filesystem::path& file);

}  // namespace tandem
