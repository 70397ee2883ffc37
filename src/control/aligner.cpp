#include "tandem/control/aligner.hpp"

#include <algorithm>
#include <limits>

namespace tandem {

int align_chunk(const ActionChunk& absolute_chunk, const Eigen::Vector3d& previous_position,
                int max_truncation) {
  const int k = std::min<int>(max_truncation, static_cast<int>(absolute_chunk.rows()));
  int best = 1;
  double best_distance = std::numeric_limits<double>::infinity();
  for (int t_s = 1; t_s <= k; ++t_s) {
    const Eigen::Vector3d p = absolute_chunk.row(t_s - 1).head<3>().transpose();
    const double distance = (p - previous_position).norm();
    // strict < keeps the smallest t_s on ties; NaN compares false and never wins
    if (distance < best_distance) {
      best_distance = distance;
      best = t_s;
    }
  }
  return best;
}

}  // namespace tandem
