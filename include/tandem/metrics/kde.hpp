#pragma once
// One-dimensional Gaussian kernel density estimate, as scipy.stats.gaussian_kde (SPEC §8).

#include <span>
#include <vector>

namespace tandem {

/// scipy.stats.gaussian_kde(samples) for 1-D data with Scott's rule: bandwidth factor
/// n^(-1/5), kernel variance = factor^2 x sample variance (ddof 1).
class GaussianKde {
 public:
  /// Throws DataError for fewer than 2 samples, non-finite samples or zero variance.
  explicit GaussianKde(std::span<const double> samples);

  /// The density at x.
  [[nodiscard]] double operator()(double x) const;
  /// The density at each of `points`.
  [[nodiscard]] std::vector<double> evaluate(std::span<const double> points) const;
  /// Scott's factor n^(-1/5).
  [[nodiscard]] double factor() const { return factor_; }
  /// The kernel's standard deviation.
  [[nodiscard]] double kernel_stddev() const { return kernel_stddev_; }

 private:
  std::vector<double> samples_;
  double factor_ = 0.0;
  double kernel_stddev_ = 0.0;
};

}  // namespace tandem
