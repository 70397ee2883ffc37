#pragma once
// What every study shares: named conditions (speed-up, steering, pull), closed-loop trials with
// the same settings as `tandem rollout`, run in parallel with one policy copy per thread.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tandem/runtime/transition.hpp"
#include "tandem/sim/profile.hpp"
#include "tandem/study/rollout.hpp"

namespace tandem {

/// A study condition by name: "base" (the demonstration rate), "speed" (the study's speed-up),
/// and "speed" with "+pull" and / or "+steer", e.g. "speed+steer+pull".
struct StudyCondition {
  std::string name;
  double speed = 1.0;  ///< execution rate / demonstration rate
  bool steer = false;
  bool pull = false;
  /// True when the condition needs basins.
  [[nodiscard]] bool steered() const { return steer || pull; }
};

/// Parses a condition name with `speed` as the speed-up; throws ConfigError listing the
/// valid names otherwise.
[[nodiscard]] StudyCondition parse_condition(const std::string& name, double speed);

/// One part of a study split across processes (`--shard i/n`, e.g. a Slurm job array): the
/// study's units (trials; participants in the user study) k with k % count == index.
struct Shard {
  int index = 0;
  int count = 1;
  /// Parses "i/n"; throws ConfigError unless 0 <= i < n.
  [[nodiscard]] static Shard parse(const std::string& text);
  /// Throws ConfigError "<study>: --shard i/n is not i/n with 0 <= i < n" when out of range.
  void validate(const char* study) const;
  /// True when unit k belongs to this shard.
  [[nodiscard]] bool contains(std::size_t k) const {
    return static_cast<int>(k % static_cast<std::size_t>(count)) == index;
  }
  /// "i/n"
  [[nodiscard]] std::string name() const;
};

/// One closed-loop trial of a study.
struct TrialSpec {
  /// Run directory or checkpoint, or ws://host:port of a policy server (tandem serve, tandem
  /// proxy), which then steers itself: such a trial's condition must not steer or pull.
  std::filesystem::path policy;
  std::string task = "mini-chair";
  sim::CollaboratorProfile person = sim::held_out_profiles().front();
  bool idle = false;          ///< an idle trial (false-commitment study)
  double time_limit_s = 0.0;  ///< 0: the task's
  int stop_after_steps = 0;   ///< 0: the whole task
  int t_exec = 8;
  StudyCondition condition;
  int particles = 16;                 ///< M when steered
  std::uint64_t seed = 0;             ///< the simulator's and the sampler's seed
  bool align = true;                  ///< chunk alignment (Eq. 3); off only to measure what it does
  TransitionStrategy transition;      ///< how chunks are joined (default: the alignment above)
  std::optional<double> latency_s;    ///< this trial's latency instead of the run's (s)
  std::filesystem::path weak_policy;  ///< BID's weaker policy, loaded like `policy`
};

/// The person of trial `trial` (paired across cells): person `trial` of `population` for `seed`,
/// or the named `profile` when `population` is empty. Throws ConfigError for an unknown name.
[[nodiscard]] sim::CollaboratorProfile trial_person(const std::string& profile,
                                                    const std::string& population, int trial,
                                                    std::uint64_t seed);

/// A task rollout (not idle) with the study's shared settings.
[[nodiscard]] TrialSpec task_trial(std::filesystem::path policy, std::string task,
                                   sim::CollaboratorProfile person, double time_limit_s, int t_exec,
                                   StudyCondition condition, int particles, std::uint64_t seed);

/// Throws ConfigError "<study>: --<option> must be >= <least>, got <value>" when value < least.
void require_at_least(const char* study, const char* option, double value, double least);

/// Settings that hold for every trial of a run.
struct TrialRunOptions {
  std::filesystem::path basins;  ///< needed when a trial is steered or pulled
  int jobs = 1;                  ///< threads; each loads every policy it runs once
  double latency_s = 0.0;        ///< simulated inference latency; > 0 runs the executor async
};

/// Runs `trials` on options.jobs threads. `consume(i, episode)` is called on a worker thread
/// for trial i (it must only touch state of its own trial); `progress` (optional) sees (done,
/// total) after each trial, one call at a time. Throws the first error a trial throws, after
/// the running trials finished.
void run_trials(const std::vector<TrialSpec>& trials, const TrialRunOptions& options,
                const std::function<void(std::size_t, const RolloutEpisode&)>& consume,
                const std::function<void(int, int)>& progress = {});

/// What a display sees of a trial as it runs (the steering video).
struct TrialDisplay {
  /// Wraps the trial's policy: the executor queries the returned one, which may call `policy`
  /// (it outlives the wrapper).
  std::function<std::unique_ptr<ChunkPolicy>(ChunkPolicy& policy)> wrap;
  /// Sees the simulator after every step.
  std::function<void(const sim::Env& env)> on_step;
};

/// Runs trial `t` of an in-process policy on this thread, with `display` looking on. Throws
/// ConfigError for a policy server or a steered trial without options.basins, and what
/// run_trials throws.
RolloutEpisode run_displayed_trial(const TrialSpec& t, const TrialRunOptions& options,
                                   const TrialDisplay& display);

/// The task a policy was trained on and its family ("dit" or "flow"), from its checkpoint.
struct PolicyIdentity {
  std::string task;
  std::string family;
  int demos = 0;  ///< demonstrations in its training dataset (train + valid)
};

/// Reads a policy's identity; throws DataError naming the checkpoint when a field is missing.
[[nodiscard]] PolicyIdentity policy_identity(const std::filesystem::path& policy);

}  // namespace tandem
