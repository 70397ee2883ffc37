#pragma once
// Recording simulated episodes in the dataset layout (SPEC §10).

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tandem/data/dataset.hpp"
#include "tandem/data/episode.hpp"
#include "tandem/sim/env.hpp"
#include "tandem/sim/teleoperator.hpp"

namespace tandem::sim {

class ExecutionNoise;
class Renderer;

/// Names and codes of the per-frame phases, for the dataset's phase_names attributes.
[[nodiscard]] std::map<std::string, int> collaborator_phase_codes();
[[nodiscard]] std::map<std::string, int> teleoperator_phase_codes();

/// The simulator settings as JSON (the dataset's env config).
[[nodiscard]] std::string env_config_json(const EnvOptions& options);

/// The header of a dataset of episodes from an Env with `options`: task, fps (its control rate),
/// env config and collaborator phase codes (robot phase codes are the recorder's to add).
[[nodiscard]] DatasetInfo dataset_info(const EnvOptions& options);

/// The low-dimensional observation keys of the dataset layout for one observation: eef_pos,
/// eef_quat, gripper, hand_{left,right}_{pos,quat} and <object>_{pos,quat}.
[[nodiscard]] std::map<std::string, Eigen::VectorXf> observation_features(const Env& env,
                                                                          const Observation& o);

/// Collects an episode frame by frame into the dataset layout (teleoperated or policy rollouts).
class EpisodeBuilder {
 public:
  /// Starts an episode of `env` with `seed`; the env must be reset by the caller.
  EpisodeBuilder(const Env& env, std::uint64_t seed);
  /// One frame: the observation with its observation_features(), the action commanded from it,
  /// the robot phase code and the camera images (camera name -> image, stored as <camera>_image).
  void add_frame(const Observation& o, const std::map<std::string, Eigen::VectorXf>& features,
                 const StateVector& action, int robot_phase,
                 const std::map<std::string, Image>& images = {});
  /// A per-frame extra under /info/<key>; call once per frame for each key used.
  void add_info(const std::string& key, const Eigen::VectorXf& value);
  /// Labelled events of the last step.
  void add_events(const std::vector<Event>& events);
  /// The record, with success and progress from the env's stats.
  [[nodiscard]] EpisodeRecord finish();

 private:
  const Env& env_;
  EpisodeRecord record_;
  std::map<std::string, std::vector<Eigen::VectorXf>> rows_;
  std::map<std::string, std::vector<Eigen::VectorXf>> info_;
  std::vector<Eigen::VectorXf> actions_;
  nlohmann::json events_ = nlohmann::json::array();
};

/// Supplies the action for an observation; `phase` receives what the robot is doing (a
/// teleoperator phase code).
using Driver = std::function<StateVector(const Observation&, int& phase)>;

/// Runs one episode from reset(seed) to done with `driver`, one frame per control step: the
/// observation, the action taken from it, the latent phase, the robot phase and every event.
/// Renders the named cameras when `renderer` is given; `reset` may change the person. With
/// `execution`, the robot executes its perturbation of each action while the action itself is
/// recorded (DART), and info/executed_action holds what was executed.
[[nodiscard]] EpisodeRecord record_episode(Env& env, std::uint64_t seed, const Driver& driver,
                                           Renderer* renderer = nullptr,
                                           const std::vector<std::string>& cameras = {},
                                           const ResetOptions& reset = {},
                                           ExecutionNoise* execution = nullptr);

/// The teleoperator (configured by `config`) as a Driver, reset for `seed`.
[[nodiscard]] Driver teleoperator_driver(Env& env, std::uint64_t seed,
                                         const TeleoperatorConfig& config = {});

}  // namespace tandem::sim
