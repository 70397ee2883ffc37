#pragma once
// The observe -> infer -> execute loop on a Robot's clock, the same in real time (inference on its
// own thread, measured latency) and in simulated time (inference inline, a set latency).

#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "tandem/control/executor.hpp"
#include "tandem/runtime/chunk_policy.hpp"
#include "tandem/runtime/robot.hpp"

namespace tandem {

/// Where the policy runs.
enum class InferenceThread {
  kInline,  ///< in tick(); the chunk is usable executor.latency_s after the request (robot time)
  kWorker,  ///< on a worker thread; usable when it arrives, latency measured and logged
};

/// Controller settings; every field has one default (docs/robot.md).
struct ControllerConfig {
  ExecutorConfig executor;  ///< T_p, T_a, speed, alignment; latency_s for kInline
  SafetyLimits limits;      ///< speeds in SI units, box, tracking bound, separation
  InferenceThread inference = InferenceThread::kInline;
  int observations_per_command = 1;     ///< observation ticks per executed command
  double history_s = 1.0;               ///< observation history kept for the policy (s)
  double max_observation_age_s = 0.25;  ///< older measurements are not acted on: the robot holds
  double max_tick_gap_s = 0.5;  ///< a later tick than this after the last: hold and re-anchor
  /// kWorker: a reply that arrives later than this after its request is dropped and asked for
  /// again (it was predicted for a scene that has moved on); the third in a row raises Error
  double max_reply_age_s = 1.0;

  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
  /// Seconds between two observation ticks.
  [[nodiscard]] double tick_period() const {
    return executor.control_period() / observations_per_command;
  }
};

/// One observation tick.
struct ControlTick {
  double time = 0.0;          ///< robot clock at the tick (s)
  double lateness_s = 0.0;    ///< how far after its deadline the tick started (s)
  ObservationFrame frame;     ///< what was observed
  bool command_tick = false;  ///< a command was due (every observations_per_command ticks)
  StateVector command = StateVector::Zero();  ///< the target in force after the tick
  bool holding = false;             ///< the command repeats the last one (no action due, or a hold)
  int chunk = -1;                   ///< the chunk of the last command (-1: a held one)
  ChunkDecision decision;           ///< of the chunk being executed
  std::vector<SafetyEvent> events;  ///< what the safety checks did at this tick
};

/// Figures of a run since construction.
struct ControllerStats {
  int ticks = 0;
  int commands = 0;
  int chunks = 0;                           ///< policy replies submitted to the executor
  int deadline_misses = 0;                  ///< ticks that started a whole tick period late or more
  std::vector<double> lateness_s;           ///< per tick
  std::vector<double> inference_latency_s;  ///< per chunk: request to usable, robot clock
  std::vector<double> policy_compute_s;     ///< per chunk: wall time inside the policy
  std::map<SafetyEventKind, int> events;    ///< interventions by kind
  /// Wall time inside the policy in all (s).
  [[nodiscard]] double policy_wall_s() const;
};

/// Runs a ChunkPolicy on a Robot:
///
///   Controller controller(config, policy, robot);
///   controller.reset();
///   controller.run([&](const ControlTick& t) { log(t); return keep_going; });
///
/// Every target that reaches Robot::command passed the executor's safety filter against the
/// tick's measurement. Non-finite or stale measurements and clocks that jump hold the last safe
/// command and are logged as SafetyEvents; they never throw.
class Controller {
 public:
  /// Throws ConfigError for invalid settings or a policy whose horizon is shorter than T_p.
  Controller(const ControllerConfig& config, ChunkPolicy& policy, Robot& robot, Rng& rng);
  ~Controller();
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  /// Starts over from the robot's current measurement (drops any chunk, pending or in flight).
  /// Throws SafetyError when the robot is not somewhere it can be commanded from, or the
  /// measurement is not finite or older than max_observation_age_s: then nothing is commanded
  /// until a tick with a sound measurement starts from it.
  void reset();
  /// One observation tick at robot.now(). Whatever it throws (the policy, the robot adapter)
  /// calls robot.emergency_stop() first, once per episode.
  ControlTick tick();
  /// tick(), `on_tick`, wait for the next deadline; until `on_tick` returns false or the robot
  /// reports kFinished. A kRestarted robot is reset() and the deadlines restart.
  void run(const std::function<bool(const ControlTick&)>& on_tick);

  /// True while a request is on the worker thread and its reply has not arrived yet.
  [[nodiscard]] bool inference_pending() const;
  /// Figures so far.
  [[nodiscard]] const ControllerStats& stats() const { return stats_; }
  /// The settings in force.
  [[nodiscard]] const ControllerConfig& config() const { return config_; }

 private:
  struct Worker;
  ControlTick unguarded_tick();
  void request(const RobotState& reference, double now);
  /// Takes the worker's reply; a hold event when it came too late to use
  std::optional<SafetyEvent> collect(double now);
  void emergency_stop(const std::string& reason);
  /// Whether a measurement `age_s` old (either way: clocks apart) may be acted on.
  [[nodiscard]] bool fresh(double age_s) const;
  /// Holds the last command; with `measurement_sound` it still passes the checks against t.frame.
  ControlTick hold_tick(ControlTick t, SafetyEventKind reason, std::string detail,
                        bool measurement_sound);
  void count(const std::vector<SafetyEvent>& events);

  ControllerConfig config_;
  ChunkPolicy& policy_;
  Robot& robot_;
  Rng& rng_;
  Executor executor_;
  std::unique_ptr<Worker> worker_;
  std::deque<ObservationFrame> history_;
  std::optional<double> last_tick_;
  double deadline_ = 0.0;
  int tick_in_episode_ = 0;
  int chunk_ = -1;
  ChunkDecision current_;
  ChunkDecision pending_;
  bool has_pending_ = false;
  bool emergency_stopped_ = false;  // in this episode
  // replies in a row that failed, or came too late: at kRepeatsToGiveUp the controller raises
  static constexpr int kRepeatsToGiveUp = 3;
  int failed_replies_ = 0;
  int late_replies_ = 0;
  ControllerStats stats_;
};

}  // namespace tandem
