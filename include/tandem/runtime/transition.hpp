#pragma once
// Chunk-transition strategies by name: how the executor joins chunks and how the policy samples
// against the plan in force (docs/transitions.md).

#include <string>
#include <vector>

#include "tandem/control/executor.hpp"
#include "tandem/runtime/local_policy.hpp"

namespace tandem {

/// One strategy: the executor's side and the policy's side.
struct TransitionStrategy {
  std::string name = "align";
  Transition transition = Transition::kAlign;
  bool align = true;  ///< Eq. 3 (kAlign only)
  Aggregate aggregate = Aggregate::kWeightedAverage;
  ChunkGuidance guidance;
  /// Sets transition, align and aggregate in `executor`; kAlign's executor asks early enough
  /// for the latency (async), the others follow their own triggers.
  void apply(ExecutorConfig& executor) const;
};

/// Every strategy name, in the study's column order: align (the paper's alignment), plain
/// (receding horizon without it), ensemble (ACT), aggregate, aggregate-latest, aggregate-average,
/// aggregate-conservative (LeRobot), rtc, bid, roll-forward (VLASH).
[[nodiscard]] const std::vector<std::string>& transition_strategy_names();

/// The strategy of `name`; throws ConfigError listing the names otherwise.
[[nodiscard]] TransitionStrategy transition_strategy(const std::string& name);

}  // namespace tandem
