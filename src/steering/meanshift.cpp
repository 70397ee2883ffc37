#include "tandem/steering/meanshift.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <unordered_map>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

void require_points(const PointSet& points, const char* what) {
  if (points.rows() == 0 || points.cols() == 0) {
    throw DataError(
        fmt::format("{}: expected at least one point (N x D with N, D >= 1), got {} x {}", what,
                    points.rows(), points.cols()));
  }
  if (!points.allFinite()) {
    throw DataError(fmt::format("{}: the points contain NaN or Inf", what));
  }
}

double squared_distance(const double* a, const double* b, Eigen::Index dim) {
  double s = 0.0;
  for (Eigen::Index d = 0; d < dim; ++d) {
    const double diff = a[d] - b[d];
    s += diff * diff;
  }
  return s;
}

// Radius queries (distance <= radius, as sklearn's radius_neighbors) over a fixed point set;
// 3-D points use a uniform grid with cells of the radius, others a linear scan.
class RadiusIndex {
 public:
  RadiusIndex(const PointSet& points, double radius)
      : points_(points), radius_(radius), radius2_(radius * radius) {
    use_grid_ = points.cols() == 3 && radius > 0.0;
    if (!use_grid_) return;
    for (Eigen::Index i = 0; i < points.rows(); ++i) {
      const auto key = cell_key(points.row(i).data());
      if (!key) {
        use_grid_ = false;
        cells_.clear();
        return;
      }
      cells_[*key].push_back(static_cast<int>(i));
    }
  }

  // indices of the points within the radius of `query`, appended to `out` (cleared first)
  void query(const double* q, std::vector<int>& out) const {
    out.clear();
    const Eigen::Index dim = points_.cols();
    if (use_grid_) {
      const auto centre = cell_coords(q);
      if (centre) {
        for (std::int64_t dx = -1; dx <= 1; ++dx) {
          for (std::int64_t dy = -1; dy <= 1; ++dy) {
            for (std::int64_t dz = -1; dz <= 1; ++dz) {
              const auto it =
                  cells_.find(pack((*centre)[0] + dx, (*centre)[1] + dy, (*centre)[2] + dz));
              if (it == cells_.end()) continue;
              for (int i : it->second) {
                if (squared_distance(q, points_.row(i).data(), dim) <= radius2_) out.push_back(i);
              }
            }
          }
        }
        std::sort(out.begin(), out.end());
        return;
      }
    }
    for (Eigen::Index i = 0; i < points_.rows(); ++i) {
      if (squared_distance(q, points_.row(i).data(), dim) <= radius2_) {
        out.push_back(static_cast<int>(i));
      }
    }
  }

 private:
  static constexpr std::int64_t kCellLimit = (std::int64_t{1} << 20) - 2;

  std::optional<std::array<std::int64_t, 3>> cell_coords(const double* p) const {
    std::array<std::int64_t, 3> c{};
    for (int d = 0; d < 3; ++d) {
      const double f = std::floor(p[d] / radius_);
      if (!(std::abs(f) <= static_cast<double>(kCellLimit))) return std::nullopt;
      c[static_cast<std::size_t>(d)] = static_cast<std::int64_t>(f);
    }
    return c;
  }
  std::optional<std::uint64_t> cell_key(const double* p) const {
    const auto c = cell_coords(p);
    if (!c) return std::nullopt;
    return pack((*c)[0], (*c)[1], (*c)[2]);
  }
  static std::uint64_t pack(std::int64_t x, std::int64_t y, std::int64_t z) {
    const auto u = [](std::int64_t v) {
      return static_cast<std::uint64_t>(v + (std::int64_t{1} << 20)) & ((1u << 21) - 1);
    };
    return (u(x) << 42) | (u(y) << 21) | u(z);
  }

  const PointSet& points_;
  double radius_;
  double radius2_;
  bool use_grid_ = false;
  std::unordered_map<std::uint64_t, std::vector<int>> cells_;
};

}  // namespace

void MeanShiftConfig::validate() const {
  if (!std::isfinite(bandwidth) || bandwidth < 0.0) {
    throw ConfigError(
        fmt::format("meanshift.bandwidth must be > 0 (or 0 to estimate it), got {}", bandwidth));
  }
  if (!(quantile > 0.0 && quantile <= 1.0)) {
    throw ConfigError(fmt::format("meanshift.quantile must be in (0, 1], got {}", quantile));
  }
  if (min_bin_freq < 1) {
    throw ConfigError(fmt::format("meanshift.min_bin_freq must be >= 1, got {}", min_bin_freq));
  }
  if (max_iter < 1) {
    throw ConfigError(fmt::format("meanshift.max_iter must be >= 1, got {}", max_iter));
  }
}

double estimate_bandwidth(const PointSet& points, double quantile) {
  require_points(points, "estimate_bandwidth");
  if (!(quantile > 0.0 && quantile <= 1.0)) {
    throw ConfigError(fmt::format("meanshift.quantile must be in (0, 1], got {}", quantile));
  }
  const Eigen::Index n = points.rows();
  const auto k =
      std::max<Eigen::Index>(1, static_cast<Eigen::Index>(static_cast<double>(n) * quantile));
  std::vector<double> d2(static_cast<std::size_t>(n));
  double total = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      d2[static_cast<std::size_t>(j)] =
          squared_distance(points.row(i).data(), points.row(j).data(), points.cols());
    }
    // the k-th smallest distance, the point itself (distance 0) being the first
    std::nth_element(d2.begin(), d2.begin() + (k - 1), d2.end());
    total += std::sqrt(d2[static_cast<std::size_t>(k - 1)]);
  }
  return total / static_cast<double>(n);
}

PointSet bin_seeds(const PointSet& points, double bin_size, int min_bin_freq) {
  const Eigen::Index dim = points.cols();
  std::map<std::vector<double>, int> counts;
  std::vector<std::vector<double>> order;  // bins in first-seen order, as Python's dict
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    std::vector<double> bin(static_cast<std::size_t>(dim));
    for (Eigen::Index d = 0; d < dim; ++d) {
      // np.round rounds half to even, as nearbyint in the default rounding mode
      bin[static_cast<std::size_t>(d)] = std::nearbyint(points(i, d) / bin_size);
    }
    auto [it, inserted] = counts.try_emplace(bin, 0);
    if (inserted) order.push_back(bin);
    ++it->second;
  }
  std::vector<const std::vector<double>*> kept;
  for (const auto& bin : order) {
    if (counts[bin] >= min_bin_freq) kept.push_back(&bin);
  }
  if (static_cast<Eigen::Index>(kept.size()) == points.rows()) return points;
  PointSet seeds(static_cast<Eigen::Index>(kept.size()), dim);
  const auto size32 = static_cast<float>(bin_size);
  for (std::size_t s = 0; s < kept.size(); ++s) {
    for (Eigen::Index d = 0; d < dim; ++d) {
      // sklearn stores the bins as float32 and scales them in float32
      const auto bin32 = static_cast<float>((*kept[s])[static_cast<std::size_t>(d)]);
      seeds(static_cast<Eigen::Index>(s), d) = static_cast<double>(bin32 * size32);
    }
  }
  return seeds;
}

MeanShiftResult mean_shift(const PointSet& points, const MeanShiftConfig& config) {
  config.validate();
  require_points(points, "mean_shift");
  const Eigen::Index dim = points.cols();
  MeanShiftResult result;
  result.bandwidth =
      config.bandwidth > 0.0 ? config.bandwidth : estimate_bandwidth(points, config.quantile);
  const double bw = result.bandwidth;
  if (!(bw > 0.0)) {
    throw DataError(fmt::format(
        "mean_shift: the estimated bandwidth is {} (all points coincide?); give a bandwidth", bw));
  }
  const PointSet seeds = config.bin_seeding ? bin_seeds(points, bw, config.min_bin_freq) : points;
  const RadiusIndex index(points, bw);
  const double stop_threshold = 1e-3 * bw;

  // climb from every seed (sklearn's _mean_shift_single_seed); equal centres collapse as in the
  // dict sklearn keys by the centre tuple, the later seed's intensity winning
  std::map<std::vector<double>, int> intensity_of;
  std::vector<int> within;
  Eigen::VectorXd mean(dim);
  Eigen::VectorXd old_mean(dim);
  for (Eigen::Index s = 0; s < seeds.rows(); ++s) {
    mean = seeds.row(s).transpose();
    int completed = 0;
    while (true) {
      index.query(mean.data(), within);
      if (within.empty()) break;
      old_mean = mean;
      mean.setZero();
      for (int i : within) mean += points.row(i).transpose();
      mean /= static_cast<double>(within.size());
      if ((mean - old_mean).norm() < stop_threshold || completed == config.max_iter) break;
      ++completed;
    }
    result.n_iter = std::max(result.n_iter, completed);
    if (!within.empty()) {
      intensity_of[std::vector<double>(mean.data(), mean.data() + dim)] =
          static_cast<int>(within.size());
    }
  }
  if (intensity_of.empty()) {
    throw DataError(fmt::format(
        "mean_shift: no point lies within bandwidth {} of any seed; increase the bandwidth or "
        "seed from the points",
        bw));
  }

  // sort by (intensity, centre) descending, as sklearn's sorted(..., reverse=True)
  std::vector<std::pair<int, std::vector<double>>> sorted;
  for (const auto& [centre, intensity] : intensity_of) sorted.emplace_back(intensity, centre);
  std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a > b; });

  // keep a centre unless it lies within the bandwidth of an already kept one
  const double bw2 = bw * bw;
  std::vector<bool> unique(sorted.size(), true);
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    if (!unique[i]) continue;
    for (std::size_t j = 0; j < sorted.size(); ++j) {
      if (j != i &&
          squared_distance(sorted[i].second.data(), sorted[j].second.data(), dim) <= bw2) {
        unique[j] = false;
      }
    }
  }
  std::vector<std::size_t> kept;
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    if (unique[i]) kept.push_back(i);
  }
  result.centers.resize(static_cast<Eigen::Index>(kept.size()), dim);
  for (std::size_t c = 0; c < kept.size(); ++c) {
    for (Eigen::Index d = 0; d < dim; ++d) {
      result.centers(static_cast<Eigen::Index>(c), d) =
          sorted[kept[c]].second[static_cast<std::size_t>(d)];
    }
    result.intensity.push_back(sorted[kept[c]].first);
  }

  // label every point by its nearest centre (cluster_all=True)
  result.labels.resize(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    int best = 0;
    double best_d2 = std::numeric_limits<double>::infinity();
    for (Eigen::Index c = 0; c < result.centers.rows(); ++c) {
      const double d2 = squared_distance(points.row(i).data(), result.centers.row(c).data(), dim);
      if (d2 < best_d2) {
        best_d2 = d2;
        best = static_cast<int>(c);
      }
    }
    result.labels[static_cast<std::size_t>(i)] = best;
  }
  return result;
}

}  // namespace tandem
