#include "tandem/metrics/jerk.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

Eigen::MatrixXd gradient(const Eigen::MatrixXd& values, const Eigen::VectorXd& timestamps) {
  const Eigen::Index n = values.rows();
  if (timestamps.size() != n || n < 2) {
    throw DataError(fmt::format(
        "gradient: expected N >= 2 samples with N timestamps, got {} samples and {} timestamps", n,
        timestamps.size()));
  }
  for (Eigen::Index i = 1; i < n; ++i) {
    if (!(timestamps[i] > timestamps[i - 1])) {
      throw DataError(
          fmt::format("gradient: timestamps must increase strictly, got {} after {} at sample {}",
                      timestamps[i], timestamps[i - 1], i));
    }
  }
  Eigen::MatrixXd out(n, values.cols());
  const Eigen::VectorXd steps = timestamps.tail(n - 1) - timestamps.head(n - 1);
  if ((steps.array() == steps[0]).all()) {
    // numpy's uniform-spacing branch: central differences
    const double dx = steps[0];
    for (Eigen::Index i = 1; i + 1 < n; ++i) {
      out.row(i) = (values.row(i + 1) - values.row(i - 1)) / (2.0 * dx);
    }
    out.row(0) = (values.row(1) - values.row(0)) / dx;
    out.row(n - 1) = (values.row(n - 1) - values.row(n - 2)) / dx;
    return out;
  }
  // the same expressions, in the same order, as numpy's uneven-spacing branch
  for (Eigen::Index i = 1; i + 1 < n; ++i) {
    const double dx1 = timestamps[i] - timestamps[i - 1];
    const double dx2 = timestamps[i + 1] - timestamps[i];
    const double a = -(dx2) / (dx1 * (dx1 + dx2));
    const double b = (dx2 - dx1) / (dx1 * dx2);
    const double c = dx1 / (dx2 * (dx1 + dx2));
    out.row(i) = a * values.row(i - 1) + b * values.row(i) + c * values.row(i + 1);
  }
  out.row(0) = (values.row(1) - values.row(0)) / (timestamps[1] - timestamps[0]);
  out.row(n - 1) =
      (values.row(n - 1) - values.row(n - 2)) / (timestamps[n - 1] - timestamps[n - 2]);
  return out;
}

JerkSeries jerk(const Eigen::MatrixXd& positions, const Eigen::VectorXd& timestamps) {
  const Eigen::Index n = positions.rows();
  if (positions.cols() != 3 || timestamps.size() != n) {
    throw DataError(
        fmt::format("jerk: expected N x 3 positions and N timestamps, got {} x {} and {}", n,
                    positions.cols(), timestamps.size()));
  }
  if (n < 7) {
    throw DataError(
        fmt::format("jerk: expected at least 7 samples (3 at each end are dropped), got {}", n));
  }
  const Eigen::MatrixXd j =
      gradient(gradient(gradient(positions, timestamps), timestamps), timestamps);
  JerkSeries series;
  series.timestamps = timestamps.segment(3, n - 6);
  series.magnitude = j.middleRows(3, n - 6).rowwise().norm();
  if (!positions.allFinite() || !series.magnitude.allFinite()) {
    throw DataError(
        "jerk: the positions or their third derivative are not finite (NaN positions, or "
        "timestamps too close together for the positions' scale)");
  }
  return series;
}

}  // namespace tandem
