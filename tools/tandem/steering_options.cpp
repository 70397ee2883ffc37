#include "steering_options.hpp"

#include "tandem/core/error.hpp"

namespace tandem::cli {

void add_steering_options(CLI::App& command, SteeringOptions& options) {
  command.add_flag("--steer", options.steer, "FK steering toward the basins");
  command.add_flag("--pull", options.pull, "basin pull");
  command.add_option("--basins", options.basins, "basins JSON (with --steer / --pull)");
  command.add_option("--particles", options.particles, "M for steering")->capture_default_str();
}

std::optional<FkSteering> make_steering(const SteeringOptions& options) {
  if (!options.any()) return std::nullopt;
  if (options.basins.empty()) {
    throw ConfigError(
        "--steer and --pull need --basins basins.json (from `tandem basins --dataset`)");
  }
  SteeringConfig sc;
  sc.steer = options.steer;
  sc.pull = options.pull;
  sc.particles = options.particles;
  return FkSteering(Basins::load(options.basins), sc);
}

}  // namespace tandem::cli
