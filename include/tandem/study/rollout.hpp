#pragma once
// Closed-loop rollouts: the runtime's Controller drives a SimRobot (simulator -> policy -> executor
// -> simulator, in simulated time), logged in the dataset layout (SPEC §1, §3).

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "tandem/control/executor.hpp"
#include "tandem/data/episode.hpp"
#include "tandem/runtime/chunk_policy.hpp"
#include "tandem/runtime/controller.hpp"
#include "tandem/sim/env.hpp"

namespace tandem {

/// Rollout settings.
struct RolloutConfig {
  sim::EnvOptions env;       ///< task, collaborator profile, idle trial, time limit
  ExecutorConfig executor;   ///< T_p, T_a, speed, alignment, latency and inference mode
  SafetyLimits limits;       ///< the one default set (docs/robot.md)
  int ticks_per_action = 2;  ///< simulator steps per executed action (20 Hz at speed 1)
  double history_s = 1.0;    ///< how much observation history to keep for the policy
  int stop_after_steps = 0;  ///< end the episode once this many task steps are done (0: all)
  /// Keep the policy's camera images in the record: 2 cameras of 84 x 84 at 20 Hz (speed 1) add
  /// 0.85 MB per simulated second (250 MB for a 5-minute idle trial; twice that at speed 2), so
  /// they are off unless asked.
  bool record_images = false;
  /// Render only the frames the policy reads (SimRobotOptions::defer_rendering; the same pixels).
  bool defer_rendering = true;
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
  /// The Controller's settings for these (inline inference, one observation per simulator step).
  [[nodiscard]] ControllerConfig controller() const;
};

/// One closed-loop episode.
struct RolloutEpisode {
  /// Observations, commanded actions, phases, events, /info per frame; camera images only with
  /// RolloutConfig::record_images.
  EpisodeRecord record;
  sim::EpisodeStats stats;
  int chunks = 0;                     ///< policy calls
  int resets = 0;                     ///< experimenter resets (the executor restarts after each)
  std::vector<StateVector> executed;  ///< every command that left the executor, in order
  std::vector<double> executed_time;  ///< simulated (physics) time of each executed command
  double policy_wall_s = 0.0;         ///< wall time inside the policy (network and steering)
  double simulator_wall_s = 0.0;      ///< wall time inside the simulator's step and render
  long images_rendered = 0;  ///< camera images rendered (one per camera and frame that was read)

  /// The executed commands' positions, one row each (N x 3).
  [[nodiscard]] Eigen::MatrixXd executed_positions() const;
  /// executed_time as a vector.
  [[nodiscard]] Eigen::VectorXd executed_times() const {
    return Eigen::Map<const Eigen::VectorXd>(executed_time.data(),
                                             static_cast<Eigen::Index>(executed_time.size()));
  }
};

/// Runs episodes of a ChunkPolicy in the simulator through the Controller. The simulator steps at
/// ticks_per_action x speed x policy rate; the executor runs one action every ticks_per_action
/// steps and the target is held in between. A request at time t uses the observation at t and its
/// chunk becomes usable at t + latency; the robot keeps executing (async) or holds (blocking)
/// meanwhile. When the simulator reports an experimenter reset, the controller restarts from the
/// restored state.
class Rollout {
 public:
  /// Throws ConfigError for invalid settings.
  Rollout(const RolloutConfig& config, ChunkPolicy& policy);
  /// One episode with the simulator seeded by `seed` and the policy's sampling by `rng`.
  /// `on_step` (optional) sees the simulated time after each step; `reset` may change the person.
  RolloutEpisode run(std::uint64_t seed, Rng& rng, const std::function<void(double)>& on_step = {},
                     const sim::ResetOptions& reset = {});
  /// The simulator.
  [[nodiscard]] sim::Env& env() { return env_; }

 private:
  RolloutConfig config_;
  ChunkPolicy& policy_;
  sim::Env env_;
};

}  // namespace tandem
