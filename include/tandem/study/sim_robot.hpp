#pragma once
// The simulator behind the Robot interface, so that the Controller that drives a real arm drives
// the studies' rollouts too.

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tandem/runtime/robot.hpp"
#include "tandem/sim/env.hpp"

namespace tandem {

/// SimRobot settings.
struct SimRobotOptions {
  /// Pace the simulation by the wall clock (`tandem run --robot sim`): now() is wall time since
  /// start() and the physics catches up with it. Otherwise now() is simulated time, counted in
  /// steps of 1 / control_hz, and wait_until() steps at once.
  bool real_time = false;
  /// Render a frame's cameras only when the policy reads them, from the poses of its tick
  /// (simulated time only: in real time every frame is rendered on the control thread, as a
  /// camera delivers it). Same pixels either way; a rollout renders ~T_a / obs_horizon times less.
  bool defer_rendering = true;
  int stop_after_steps = 0;  ///< report kFinished once this many task steps are done (0: all)
};

/// `options` rendering at the size of `cameras` (the policy's trained size); throws ConfigError
/// when the cameras differ in size, since the simulator renders every camera at one size.
[[nodiscard]] sim::EnvOptions with_camera_size(sim::EnvOptions options,
                                               const std::vector<Camera>& cameras);

/// A sim::Env as a Robot: observe() reports the person's hands and the cameras a policy asked
/// for (rendered when read, see SimRobotOptions::defer_rendering); command() sets the target the
/// simulated arm tracks; wait_until() steps. Its frames render through the Env, which must
/// outlive them.
class SimRobot final : public Robot {
 public:
  /// The Env must outlive the SimRobot.
  explicit SimRobot(sim::Env& env, SimRobotOptions options = {});

  /// Starts an episode of the Env with `seed` (the arm holds its measured pose); `reset` may
  /// change the person.
  void start(std::uint64_t seed, const sim::ResetOptions& reset = {});
  [[nodiscard]] ObservationFrame observe() override;
  void command(const StateVector& target) override { target_ = target; }
  [[nodiscard]] double now() override;
  RobotStatus wait_until(double time) override;
  void emergency_stop(const std::string& reason) noexcept override;
  /// Throws ConfigError when a camera's size is not the one the Env renders (see
  /// with_camera_size).
  void set_cameras(const std::vector<Camera>& cameras) override;

  /// Called after every simulator step with its result (events, observation).
  void on_step(std::function<void(const sim::StepResult&)> observer) {
    observer_ = std::move(observer);
  }
  /// The simulator's current observation (what observe() turned into a frame).
  [[nodiscard]] const sim::Observation& observation() const { return observation_; }
  /// The camera images of the last observe(), by camera name (rendered now if deferred).
  [[nodiscard]] std::map<std::string, Image> views();
  /// Why the robot stopped, if emergency_stop() was called.
  [[nodiscard]] const std::optional<std::string>& stop_reason() const { return stop_reason_; }
  /// Wall time spent rendering and stepping (s).
  [[nodiscard]] double simulator_wall_s() const;
  /// Camera images rendered so far (one per camera and frame read).
  [[nodiscard]] long images_rendered() const;

 private:
  struct Rendering;
  class SnapshotImages;
  RobotStatus step_once();

  sim::Env& env_;
  SimRobotOptions options_;
  std::vector<std::string> cameras_;
  sim::Observation observation_;
  std::optional<ObservationFrame> frame_;  ///< observe()'s result for the current step
  std::shared_ptr<Rendering> rendering_;   ///< shared with the frames that render later
  StateVector target_ = StateVector::Zero();
  std::function<void(const sim::StepResult&)> observer_;
  std::optional<std::string> stop_reason_;
  std::chrono::steady_clock::time_point started_{};
  long steps_ = 0;  ///< simulator steps since start()
  double simulator_wall_s_ = 0.0;
};

}  // namespace tandem
