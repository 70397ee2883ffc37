#pragma once
// Receding-horizon execution of action chunks: T_p, T_a, speed-up, alignment, latency (SPEC §3).

#include <deque>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "tandem/control/safety_filter.hpp"
#include "tandem/core/action.hpp"

namespace tandem {

/// When the executor asks for the next chunk.
enum class InferenceMode {
  kBlocking,  ///< once the current chunk is used up; the robot holds its target until it arrives
  kAsync,     ///< early enough that a chunk with the configured latency arrives as the old one ends
};

/// Executor settings; defaults follow the paper.
struct ExecutorConfig {
  int t_pred = 16;               ///< T_p: actions per chunk
  int t_exec = 8;                ///< T_a: actions executed per chunk before replanning
  int max_truncation = 3;        ///< k of Eq. 3 (capped at T_a)
  bool align = true;             ///< apply Eq. 3 to every chunk after the first
  double policy_rate_hz = 10.0;  ///< rate of the actions in the training data
  double speed = 1.0;            ///< execution rate = speed x policy_rate_hz
  InferenceMode mode = InferenceMode::kBlocking;
  double latency_s = 0.0;  ///< expected inference latency, for kAsync's request time (s)

  /// Throws ConfigError naming the field unless 1 <= T_a <= T_p, k >= 1, rates > 0 and
  /// latency >= 0.
  void validate() const;
  /// Seconds between two commands: 1 / (speed x policy_rate_hz).
  [[nodiscard]] double control_period() const { return 1.0 / (speed * policy_rate_hz); }
};

/// One control tick's output.
struct ExecutorStep {
  StateVector command;               ///< absolute target; passed the safety filter
  bool holding = false;              ///< no action was due: the last safe command is repeated
  int chunk = -1;                    ///< 0-based number of the chunk the command came from
  int step_in_chunk = 0;             ///< 1-based index h of the action within its chunk
  std::optional<int> aligned_start;  ///< t_s* (1-based) when a chunk was installed this tick
  std::vector<SafetyEvent> events;   ///< what the safety filter did
};

/// Runs chunks on a robot one control tick at a time; the caller owns the clock and the policy:
///
///   executor.reset(state, now);
///   every control_period(): if (executor.needs_chunk()) executor.submit(policy(obs), ...);
///                           robot.command(executor.step(obs.state, now).command);
class Executor {
 public:
  /// Throws ConfigError when the configuration or limits are invalid.
  Executor(const ExecutorConfig& config, const SafetyLimits& limits);

  /// Starts an episode from the measured state at time `now` (s), dropping any queued or pending
  /// chunk; throws SafetyError if the state is unsafe or `now` is not finite (the executor then
  /// refuses to step until a reset works).
  void reset(const RobotState& state, double now);
  /// True when the caller should run the policy on the newest observation and submit the chunk.
  [[nodiscard]] bool needs_chunk() const;
  /// Hands over a chunk predicted from an observation whose state was `reference`; it becomes
  /// usable at `ready_at` (request time + latency). Throws DataError when it has fewer than T_p
  /// rows, SafetyError when `ready_at` is not finite.
  void submit(const ActionChunk& chunk, const ActionMask& mask, const RobotState& reference,
              double ready_at);
  /// One control tick at time `now` with the newest measured state and, where a tracker reports
  /// them, the person's hands (for the separation limit). Every command, held ones included,
  /// passes the safety filter against this measurement. Throws SafetyError unless reset()
  /// succeeded, or when `now` is not finite or earlier than the previous tick's.
  ExecutorStep step(const RobotState& observed, double now,
                    std::span<const Eigen::Vector3d> hands = {});
  /// Holds the last safe command for `reason` and drops every queued or pending chunk (one
  /// predicted before a fault may no longer fit the robot); with a sound `measured` scene the
  /// held target also passes the tracking bound and the separation limit. Throws SafetyError
  /// unless reset() succeeded.
  ExecutorStep hold(SafetyEventKind reason, std::string detail,
                    const std::optional<MeasuredScene>& measured = std::nullopt);
  /// True once reset() succeeded: step() and hold() have a safe command to start from.
  [[nodiscard]] bool started() const { return filter_.started() && last_tick_.has_value(); }
  /// Replaces the expected inference latency (s) that kAsync requests ahead by, e.g. with the
  /// measured one; throws ConfigError unless finite and >= 0.
  void set_expected_latency(double latency_s);

  /// The settings in force.
  [[nodiscard]] const ExecutorConfig& config() const { return config_; }
  /// Chunks installed since reset.
  [[nodiscard]] int chunks_executed() const { return chunk_count_; }
  /// The last command that left the executor.
  [[nodiscard]] const StateVector& last_command() const { return filter_.last_command(); }
  /// The safety filter (its limits and per-tick steps).
  [[nodiscard]] const SafetyFilter& safety() const { return filter_; }

 private:
  struct Pending {
    ActionChunk absolute;
    double ready_at;
  };
  struct Queued {
    StateVector target;
    int chunk;
    int h;
  };

  void install(const Pending& pending, ExecutorStep& out);

  ExecutorConfig config_;
  SafetyFilter filter_;
  std::optional<Pending> pending_;
  std::deque<Queued> queue_;
  int chunk_count_ = 0;
  std::optional<double> last_tick_;  ///< the newest tick time; none until a reset succeeds
};

}  // namespace tandem
