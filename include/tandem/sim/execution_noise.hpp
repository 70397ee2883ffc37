#pragma once
// Perturbed demonstrations (DART, Laskey et al. 2017): the robot executes a perturbed version of
// the teleoperator's command while the dataset records the command itself, so the demos hold the
// expert's corrections from states its clean commands never reach (docs/simulator.md).

#include <cstdint>
#include <vector>

#include "tandem/core/random.hpp"
#include "tandem/core/robot_state.hpp"
#include "tandem/sim/env.hpp"
#include "tandem/sim/events.hpp"
#include "tandem/sim/profile.hpp"

namespace tandem::sim {

/// How the executed command departs from the teleoperator's. All zero (the default): not at all.
struct ExecutionNoiseConfig {
  /// Stationary standard deviation of an Ornstein-Uhlenbeck offset added to the position target,
  /// in x and y; z gets half of it (m).
  double position_sd = 0.0;
  double time_constant = 1.0;  ///< correlation time of the offset (s)
  /// The offset applies in full while the teleoperator's command moves at least this fast and in
  /// proportion below it, so that it vanishes where the command stands still (m/s).
  double full_offset_speed = 0.1;
  /// Chance, at each hand-over (the simulator's event: an item left the gripper for the person's
  /// hand), that the gripper closes again, on nothing or on the item, while the teleoperator's
  /// command stays open.
  double reclose_probability = 0.0;
  Range reclose_after{0.2, 0.5};  ///< open this long after the release first (s)
  Range reclose_for{0.3, 1.0};    ///< then closed this long (s)

  /// Throws ConfigError naming the field unless every value is finite and in range.
  void validate() const;
  /// True when anything is perturbed.
  [[nodiscard]] bool active() const { return position_sd > 0.0 || reclose_probability > 0.0; }
};

/// One episode's perturbation, seeded: the same seed gives the same executed commands for the
/// same commands and observations.
class ExecutionNoise {
 public:
  /// Validates `config` (ConfigError).
  ExecutionNoise(const ExecutionNoiseConfig& config, std::uint64_t seed);

  /// What the robot executes for `commanded`, the teleoperator's target taken from `observed`;
  /// `events` are those of the step that led to `observed`. Called once per control step, in
  /// time order; draws nothing for a part whose setting is 0.
  [[nodiscard]] StateVector perturb(const StateVector& commanded, const Observation& observed,
                                    const std::vector<Event>& events);

 private:
  ExecutionNoiseConfig config_;
  Rng rng_;
  Eigen::Vector3d offset_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d last_command_ = Eigen::Vector3d::Zero();
  double last_time_ = -1.0;
  double reclose_from_ = -1.0;
  double reclose_until_ = -1.0;
};

}  // namespace tandem::sim
