#pragma once
// The simulated user study (paper Sec. 7): participants drawn around the held-out people each
// work with two configurations (by default T_a = 4 vs T_a = 12 + steer + pull) in counterbalanced
// order; time on task, mistakes, failures and hand-over collisions with paired t-tests.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/sim/env.hpp"
#include "tandem/study/study_trials.hpp"

namespace tandem {

/// The study's two configurations, participants and inputs.
struct UserStudyConfig {
  std::filesystem::path policy;    ///< run directory or checkpoint; its task is the study's
  std::filesystem::path basins;    ///< for a steered condition
  std::vector<int> t_exec{4, 12};  ///< T_a of configuration A and B
  std::vector<std::string> conditions{"speed", "speed+steer+pull"};  ///< of A and B
  int participants = 16;
  double speed = 1.5;
  double duration_s = 0.0;  ///< 0: the task's time limit
  /// "drawn": each participant is sim::draw_participant; otherwise one named profile for all.
  std::string profile = "drawn";
  std::string population;  ///< non-empty: participant p is person p of it (not profile)
  /// A participant's second session is this much faster at their own work (they know the task
  /// by then): what counterbalancing the order protects against.
  double practice = 0.9;
  std::uint64_t seed = 0;
  int particles = 16;
  double latency_ms = 0.0;  ///< simulated inference latency (async execution)
  int jobs = 1;
  Shard shard;  ///< the participants (both sessions each) this process runs
  /// Throws ConfigError naming the field when a value is out of range or unknown.
  void validate() const;
};

/// One participant's session with one configuration: a row of sessions.csv.
struct UserSession {
  int participant = 0;
  std::string profile;
  int session = 0;            ///< 0 first, 1 second
  std::string configuration;  ///< e.g. "T_a=12 speed+steer+pull"
  std::uint64_t seed = 0;
  sim::EpisodeStats stats;  ///< time on task (duration), mistakes, failures, collisions, ...
};

/// Runs both sessions of this shard's participants on config.jobs threads; participant p does
/// configuration A first when p is even, B first otherwise.
[[nodiscard]] std::vector<UserSession> run_user_study(
    const UserStudyConfig& config, const std::function<void(int, int)>& progress = {});

/// Writes sessions.csv, summary.md (mean (SD) per configuration and paired t-tests, A - B, as
/// scipy.stats.ttest_rel; "-" with fewer than 2 participants), time.svg, events.svg and
/// index.html into `dir`. Throws DataError when a participant does not have exactly one session
/// with each configuration.
void write_user_study_report(const std::filesystem::path& dir,
                             const std::vector<UserSession>& sessions);

/// Reads a sessions.csv back (to merge shards); throws DataError naming the line.
[[nodiscard]] std::vector<UserSession> read_user_sessions(const std::filesystem::path& file);

}  // namespace tandem
