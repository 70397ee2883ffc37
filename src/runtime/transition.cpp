#include "tandem/runtime/transition.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "tandem/core/error.hpp"

namespace tandem {

void TransitionStrategy::apply(ExecutorConfig& executor) const {
  executor.transition = transition;
  executor.align = align;
  executor.aggregate = aggregate;
}

const std::vector<std::string>& transition_strategy_names() {
  static const std::vector<std::string> names{"align",
                                              "plain",
                                              "ensemble",
                                              "aggregate",
                                              "aggregate-latest",
                                              "aggregate-average",
                                              "aggregate-conservative",
                                              "rtc",
                                              "bid",
                                              "roll-forward"};
  return names;
}

TransitionStrategy transition_strategy(const std::string& name) {
  TransitionStrategy s;
  s.name = name;
  if (name == "align") return s;
  if (name == "plain") {
    s.align = false;
    return s;
  }
  s.align = false;
  if (name == "ensemble") {
    s.transition = Transition::kTemporalEnsemble;
  } else if (name == "aggregate" || name.rfind("aggregate-", 0) == 0) {
    s.transition = Transition::kAggregate;
    if (name == "aggregate-latest") {
      s.aggregate = Aggregate::kLatestOnly;
    } else if (name == "aggregate-average") {
      s.aggregate = Aggregate::kAverage;
    } else if (name == "aggregate-conservative") {
      s.aggregate = Aggregate::kConservative;
    } else if (name != "aggregate") {
      s.name.clear();
    }
  } else if (name == "rtc") {
    s.transition = Transition::kRtc;
    s.guidance.kind = ChunkGuidance::Kind::kRtc;
  } else if (name == "bid") {
    s.guidance.kind = ChunkGuidance::Kind::kBid;
  } else if (name == "roll-forward") {
    s.transition = Transition::kRollForward;
  } else {
    s.name.clear();
  }
  if (s.name.empty()) {
    throw ConfigError(fmt::format("unknown chunk-transition strategy \"{}\": one of {}", name,
                                  fmt::join(transition_strategy_names(), ", ")));
  }
  return s;
}

}  // namespace tandem
