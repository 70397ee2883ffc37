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

LeakageCount action_leakage(const std::vector<std::int32_t>& robot_phase, std::int32_t waiting_code,
                            int stride, int t_pred) {
  if (stride < 1 || t_pred < 1) {
    throw ConfigError(
        fmt::format("leakage: stride and T_p must be >= 1, got {} and {}", stride, t_pred));
  }
  LeakageCount count;
  const auto n = static_cast<std::ptrdiff_t>(robot_phase.size());
  for (std::ptrdiff_t i = 0; i < n; i += stride) {
    if (robot_phase[static_cast<std::size_t>(i)] != waiting_code) continue;
    ++count.waiting_windows;
    for (int h = 1; h < t_pred; ++h) {
      const std::ptrdiff_t j =
          std::min<std::ptrdiff_t>(i + static_cast<std::ptrdiff_t>(h) * stride, n - 1);
      if (robot_phase[static_cast<std::size_t>(j)] != waiting_code) {
        ++count.leaking_windows;
        break;
      }
    }
  }
  return count;
}

}  // namespace tandem
