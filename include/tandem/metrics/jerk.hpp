#pragma once
// Jerk of an end-effector trajectory with numpy.gradient semantics (SPEC §8).

#include <Eigen/Core>

namespace tandem {

/// numpy.gradient(values, timestamps, axis=0, edge_order=1) for N x D samples at strictly
/// increasing timestamps (N >= 2): second-order central differences for uneven spacing inside,
/// first-order differences at both ends; numpy's central differences when the spacing is exactly
/// uniform. Throws DataError when the shapes disagree or timestamps do not increase strictly.
[[nodiscard]] Eigen::MatrixXd gradient(const Eigen::MatrixXd& values,
                                       const Eigen::VectorXd& timestamps);

/// Per-sample jerk magnitude and the timestamps it belongs to.
struct JerkSeries {
  Eigen::VectorXd timestamps;  ///< t_i of the reported samples
  Eigen::VectorXd magnitude;   ///< ||j_i|| (m/s^3)
};

/// ||d^3x/dt^3|| from gradient() applied three times, for the samples untouched by any edge
/// formula (the first 3 and the last 3 are dropped). Needs N >= 7 positions (N x 3); throws
/// DataError otherwise.
[[nodiscard]] JerkSeries jerk(const Eigen::MatrixXd& positions, const Eigen::VectorXd& timestamps);

}  // namespace tandem
