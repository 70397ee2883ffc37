#include "tandem/steering/waiting_frames.hpp"

#include <fmt/format.h>

#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem {

void WaitingConfig::validate() const {
  if (!std::isfinite(max_speed) || max_speed <= 0.0) {
    throw ConfigError(fmt::format("waiting.max_speed must be positive (m/s), got {}", max_speed));
  }
  if (!std::isfinite(min_duration) || min_duration <= 0.0) {
    throw ConfigError(
        fmt::format("waiting.min_duration must be positive (s), got {}", min_duration));
  }
}

std::vector<int> waiting_frames(const Eigen::VectorXd& timestamps, const Eigen::MatrixXd& positions,
                                const WaitingConfig& config) {
  config.validate();
  const Eigen::Index n = timestamps.size();
  if (positions.rows() != n || positions.cols() != 3) {
    throw DataError(fmt::format("waiting_frames: expected positions of shape {} x 3, got {} x {}",
                                n, positions.rows(), positions.cols()));
  }
  std::vector<int> frames;
  Eigen::Index run_start = -1;  // first frame of the current run of slow segments
  const auto close_run = [&](Eigen::Index last_frame) {
    if (run_start >= 0 && timestamps[last_frame] - timestamps[run_start] >= config.min_duration) {
      for (Eigen::Index i = run_start; i <= last_frame; ++i) frames.push_back(static_cast<int>(i));
    }
    run_start = -1;
  };
  for (Eigen::Index i = 0; i + 1 < n; ++i) {
    const double dt = timestamps[i + 1] - timestamps[i];
    if (!(dt > 0.0)) {
      throw DataError(fmt::format(
          "waiting_frames: timestamps must increase strictly, got {} then {} at frame {}",
          timestamps[i], timestamps[i + 1], i + 1));
    }
    const double speed = (positions.row(i + 1) - positions.row(i)).norm() / dt;
    if (speed < config.max_speed) {
      if (run_start < 0) run_start = i;
    } else {
      close_run(i);
    }
  }
  if (n > 0) close_run(n - 1);
  return frames;
}

}  // namespace tandem
