#include "tandem/core/min_jerk.hpp"

#include <algorithm>

namespace tandem {

double min_jerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
}

Eigen::Vector3d MinJerkSegment::at(double t) const {
  const double u = duration > 0.0 ? (t - start) / duration : 1.0;
  return from + min_jerk(u) * (to - from);
}

double move_duration(double distance, double speed, double minimum) {
  return std::max(minimum, distance / std::max(speed, 1e-6));
}

}  // namespace tandem
