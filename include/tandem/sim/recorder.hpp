#pragma once
// Recording simulated episodes in the dataset layout (SPEC §10).

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tandem/data/episode.hpp"
#include "tandem/sim/env.hpp"

namespace tandem::sim {

class Renderer;

/// Names and codes of the per-frame phases, for the dataset's phase_names attributes.
[[nodiscard]] std::map<std::string, int> collaborator_phase_codes();
[[nodiscard]] std::map<std::string, int> teleoperator_phase_codes();

/// The simulator settings as JSON (the dataset's env config).
[[nodiscard]] std::string env_config_json(const EnvOptions& options);

/// Supplies the action for an observation; `phase` receives what the robot is doing (a
/// teleoperator phase code).
using Driver = std::function<StateVector(const Observation&, int& phase)>;

/// Runs one episode from reset(seed) to done with `driver`, one frame per control step: the
/// observation, the action taken from it, the latent phase, the robot phase and every event.
/// Renders the named cameras when `renderer` is given.
[[nodiscard]] EpisodeRecord record_episode(Env& env, std::uint64_t seed, const Driver& driver,
                                           Renderer* renderer = nullptr,
                                           const std::vector<std::string>& cameras = {});

/// The teleoperator as a Driver, reset for `seed`.
[[nodiscard]] Driver teleoperator_driver(Env& env, std::uint64_t seed);

}  // namespace tandem::sim
