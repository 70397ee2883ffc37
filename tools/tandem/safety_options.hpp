#pragma once
// The safety-limit flags (SI units) shared by tandem serve, tandem run and tandem rollout.

#include <CLI/CLI.hpp>
#include <vector>

#include "tandem/control/safety_filter.hpp"

namespace tandem::cli {

/// The flags' values; apply() writes the box corners into `limits`.
struct SafetyOptions {
  SafetyLimits limits;
  std::vector<double> workspace_min{limits.workspace_min.begin(), limits.workspace_min.end()};
  std::vector<double> workspace_max{limits.workspace_max.begin(), limits.workspace_max.end()};
  bool no_separation = false;

  /// The limits the flags describe (validated by whoever uses them).
  [[nodiscard]] SafetyLimits apply() const;
};

/// Adds --workspace-min/max, --max-speed, --max-angular-speed, --max-gripper-speed,
/// --tracking-bound, --protective-distance and --no-separation to `command`.
void add_safety_options(CLI::App& command, SafetyOptions& options);

}  // namespace tandem::cli
