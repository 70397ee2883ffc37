#pragma once
// --steer, --pull, --basins and --particles, shared by the commands that sample a policy.

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "tandem/steering/fk_steering.hpp"

namespace tandem::cli {

/// What the steering flags asked for.
struct SteeringOptions {
  bool steer = false;
  bool pull = false;
  std::string basins;
  int particles = 16;

  /// True when --steer or --pull was given.
  [[nodiscard]] bool any() const { return steer || pull; }
};

/// Adds the four flags to `command`.
void add_steering_options(CLI::App& command, SteeringOptions& options);

/// The steering the flags describe, or none; throws ConfigError when --steer or --pull lack
/// --basins.
[[nodiscard]] std::optional<FkSteering> make_steering(const SteeringOptions& options);

}  // namespace tandem::cli
