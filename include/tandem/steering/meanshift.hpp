#pragma once
// Flat-kernel MeanShift with scikit-learn's semantics (sklearn.cluster.MeanShift 1.2, SPEC §4).

#include <Eigen/Core>
#include <vector>

namespace tandem {

/// Points, one per row (any dimension; basins use 3-D positions).
using PointSet = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// MeanShift settings, named and defaulted as in sklearn.cluster.MeanShift.
struct MeanShiftConfig {
  double bandwidth = 0.0;    ///< 0: estimate_bandwidth(points, quantile)
  double quantile = 0.3;     ///< quantile for the bandwidth estimate
  bool bin_seeding = false;  ///< seed from grid bins of size bandwidth instead of every point
  int min_bin_freq = 1;      ///< bins with fewer points give no seed
  int max_iter = 300;        ///< iterations per seed

  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// Result of MeanShift: centres sorted by intensity, one label per point.
struct MeanShiftResult {
  double bandwidth = 0.0;
  PointSet centers;            ///< cluster_centers_
  std::vector<int> labels;     ///< labels_: index of the nearest centre per point
  std::vector<int> intensity;  ///< points in each centre's last window
  int n_iter = 0;              ///< n_iter_: the most iterations any seed ran
};

/// sklearn.cluster.estimate_bandwidth: mean over points of the distance to the k-th nearest
/// neighbour, k = max(1, int(N * quantile)), the point itself counting as the first.
/// Throws DataError for an empty point set, ConfigError for a quantile outside (0, 1].
[[nodiscard]] double estimate_bandwidth(const PointSet& points, double quantile = 0.3);

/// sklearn.cluster.get_bin_seeds: grid-bin centres (bins = round(x / bin_size), half to even,
/// held in float32 as sklearn does) with at least min_bin_freq points; the points themselves when
/// every bin is distinct.
[[nodiscard]] PointSet bin_seeds(const PointSet& points, double bin_size, int min_bin_freq);

/// sklearn.cluster.MeanShift(...).fit(points). Throws DataError for an empty point set or when no
/// seed has a point within the bandwidth.
[[nodiscard]] MeanShiftResult mean_shift(const PointSet& points, const MeanShiftConfig& config);

}  // namespace tandem
