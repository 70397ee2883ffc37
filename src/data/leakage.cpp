#include "tandem/data/leakage.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "tandem/core/error.hpp"

namespace tandem {

LeakageCount& LeakageCount::operator+=(const LeakageCount& other) {
  waiting_windows += other.waiting_windows;
  leaking_windows += other.leaking_windows;
  return *this;
}

LeakageCount action_leakage(const std::vector<std::int32_t>& robot_phase,
                            const std::vector<std::int32_t>& waiting_codes, int stride,
                            int t_pred) {
  LeakageCount total;
  for (const auto& [_, count] :
       action_leakage_by_transition(robot_phase, waiting_codes, stride, t_pred))
    total += count;
  return total;
}

std::map<PhaseTransition, LeakageCount> action_leakage_by_transition(
    const std::vector<std::int32_t>& robot_phase, const std::vector<std::int32_t>& waiting_codes,
    int stride, int t_pred) {
  if (stride < 1 || t_pred < 1) {
    throw ConfigError(
        fmt::format("leakage: stride and T_p must be >= 1, got {} and {}", stride, t_pred));
  }
  const auto waiting = [&](std::int32_t phase) {
    return std::find(waiting_codes.begin(), waiting_codes.end(), phase) != waiting_codes.end();
  };
  const auto n = static_cast<std::ptrdiff_t>(robot_phase.size());
  const auto phase = [&](std::ptrdiff_t i) { return robot_phase[static_cast<std::size_t>(i)]; };
  // the phase that ends the waiting stretch through each frame (scanned backwards)
  std::vector<std::int32_t> ends(robot_phase.size(), kEpisodeEnd);
  for (std::ptrdiff_t i = n - 2; i >= 0; --i) {
    ends[static_cast<std::size_t>(i)] =
        waiting(phase(i + 1)) ? ends[static_cast<std::size_t>(i + 1)] : phase(i + 1);
  }
  std::map<PhaseTransition, LeakageCount> counts;
  for (std::ptrdiff_t i = 0; i < n; i += stride) {
    if (!waiting(phase(i))) continue;
    LeakageCount& count = counts[{phase(i), ends[static_cast<std::size_t>(i)]}];
    ++count.waiting_windows;
    for (int h = 1; h < t_pred; ++h) {
      const std::ptrdiff_t j =
          std::min<std::ptrdiff_t>(i + static_cast<std::ptrdiff_t>(h) * stride, n - 1);
      if (!waiting(phase(j))) {
        ++count.leaking_windows;
        break;
      }
    }
  }
  return counts;
}

}  // namespace tandem
