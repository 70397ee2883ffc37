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

/// How consecutive chunks are joined (docs/transitions.md has each one's formula and source).
enum class Transition {
  kAlign,             ///< T_a actions of each chunk from its arrival; Eq. 3 alignment when `align`
  kTemporalEnsemble,  ///< ACT: a chunk every tick; each step the exp(-m i)-weighted mean (i = 0
                      ///< oldest) of every chunk's action stamped for it
  kAggregate,         ///< LeRobot async: a chunk once the queue holds <= queue_threshold x T_p
                      ///< actions; overlapping steps merged by `aggregate`
  kRtc,               ///< Real-Time Chunking: actions stamped from the request, so the first
                      ///< d (the delay) come from the previous chunk; a request every T_a steps
  kRollForward,       ///< VLASH: T_a actions from arrival, requested with the state commanded
                      ///< when the chunk will start (ChunkContext::execution_state)
};

/// LeRobot's aggregate f(old, new) for a step both the queue and a new chunk hold.
enum class Aggregate {
  kWeightedAverage,  ///< 0.3 old + 0.7 new (LeRobot's default)
  kLatestOnly,       ///< new
  kAverage,          ///< 0.5 old + 0.5 new
  kConservative,     ///< 0.7 old + 0.3 new
};

/// The weight of the old action in `aggregate` (0.3, 0, 0.5, 0.7).
[[nodiscard]] double aggregate_old_weight(Aggregate aggregate);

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
  Transition transition = Transition::kAlign;
  double ensemble_decay = 0.01;                       ///< m of kTemporalEnsemble (ACT's default)
  Aggregate aggregate = Aggregate::kWeightedAverage;  ///< f of kAggregate
  double queue_threshold = 0.5;  ///< kAggregate's chunk_size_threshold g, in [0, 1]

  /// Throws ConfigError naming the field unless 1 <= T_a <= T_p, k >= 1, rates > 0,
  /// latency >= 0, m >= 0 and 0 <= g <= 1.
  void validate() const;
  /// Seconds between two commands: 1 / (speed x policy_rate_hz).
  [[nodiscard]] double control_period() const { return 1.0 / (speed * policy_rate_hz); }
};

/// What the executor has committed to when a chunk is requested: what RTC inpaints, BID stays
/// coherent with and state roll-forward conditions on.
struct ChunkContext {
  /// Absolute targets the newest chunk holds for the steps from the request on (row 0: the step
  /// the request is made at); empty for the first chunk and after a hold.
  ActionChunk planned;
  /// Control steps the reply is expected to take (RTC's d): planned rows 0..d-1 execute first.
  int delay_steps = 0;
  /// kRollForward: the target commanded just before the requested chunk starts.
  std::optional<StateVector> execution_state;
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
  /// Forgets the episode: step() and hold() refuse until a reset() succeeds (e.g. when the
  /// measurement to start from was stale).
  void stop();
  /// True when the caller should run the policy on the newest observation and submit the chunk.
  [[nodiscard]] bool needs_chunk() const;
  /// What a request made now should know of the chunks in force.
  [[nodiscard]] ChunkContext context() const;
  /// The number of the next step() call since reset (0-based): what a request is stamped with.
  [[nodiscard]] long step_index() const { return step_; }
  /// Hands over a chunk predicted from an observation whose state was `reference`; it becomes
  /// usable at `ready_at` (request time + latency). `requested_at_step` is step_index() when the
  /// observation was taken (default: now); RTC, ACT and LeRobot stamp the chunk's actions from
  /// it. Throws DataError when it has fewer than T_p rows, SafetyError when `ready_at` is not
  /// finite.
  void submit(const ActionChunk& chunk, const ActionMask& mask, const RobotState& reference,
              double ready_at, std::optional<long> requested_at_step = std::nullopt);
  /// One control tick at time `now` with the newest measured state and, where a tracker reports
  /// them, the person's hands (for the separation limit), measured at `measured_at` (default:
  /// now; the hands' speeds come from its differences). Every command, held ones included,
  /// passes the safety filter against this measurement. Throws SafetyError unless reset()
  /// succeeded, or when `now` or `measured_at` is not finite or `now` is earlier than the
  /// previous tick's.
  ExecutorStep step(const RobotState& observed, double now,
                    std::span<const Eigen::Vector3d> hands = {},
                    std::optional<double> measured_at = std::nullopt);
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
    long requested_at;
  };
  struct Queued {
    StateVector target;
    int chunk;
    int h;
    long step;  ///< the step it is for
  };
  /// A chunk with the step its row 0 stands for.
  struct Stamped {
    ActionChunk absolute;
    long row0_step;
    int chunk;
  };

  void install(const Pending& pending, long step, ExecutorStep& out);
  void merge_aggregate(const Pending& pending, long now_step);
  [[nodiscard]] std::optional<Queued> ensembled(long step) const;
  void clear_plan();

  ExecutorConfig config_;
  SafetyFilter filter_;
  std::optional<Pending> pending_;
  std::deque<Queued> queue_;
  std::optional<Stamped> newest_;  ///< the newest installed chunk
  std::deque<Stamped> ensemble_;   ///< kTemporalEnsemble: the chunks covering a future step
  long step_ = 0;
  int chunk_count_ = 0;
  std::optional<double> last_tick_;  ///< the newest tick time; none until a reset succeeds
};

}  // namespace tandem
