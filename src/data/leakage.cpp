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
  if (stride < 1 || t_pred < 1) {
    throw ConfigError(
        fmt::format("leakage: stride and T_p must be >= 1, got {} and {}", stride, t_pred));
  }
  const auto waiting = [&](std::int32_t phase) {
    return std::find(waiting_codes.begin(), waiting_codes.end(), phase) != waiting_codes.end();
  };
  LeakageCount count;
  const auto n = static_cast<std::ptrdiff_t>(robot_phase.size());
  for (std::ptrdiff_t i = 0; i < n; i += stride) {
    if (!waiting(robot_phase[static_cast<std::size_t>(i)])) continue;
    ++count.waiting_windows;
    for (int h = 1; h < t_pred; ++h) {
      const std::ptrdiff_t j =
          std::min<std::ptrdiff_t>(i + static_cast<std::ptrdiff_t>(h) * stride, n - 1);
      if (!waiting(robot_phase[static_cast<std::size_t>(j)])) {
        ++count.leaking_windows;
        break;
      }
    }
  }
  return count;
}

}  // namespace tandem
