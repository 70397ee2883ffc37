#include "tandem/core/statistics.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {
void require_values(std::span<const double> values, const char* what) {
  if (values.empty()) throw DataError(fmt::format("{}: expected at least one value", what));
}
}  // namespace

double mean(std::span<const double> values) {
  require_values(values, "mean");
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum / static_cast<double>(values.size());
}

double standard_deviation(std::span<const double> values, int ddof) {
  if (static_cast<int>(values.size()) <= ddof) {
    throw DataError(fmt::format("standard_deviation: expected more than {} values, got {}", ddof,
                                values.size()));
  }
  const double m = mean(values);
  double ss = 0.0;
  for (double v : values) ss += (v - m) * (v - m);
  return std::sqrt(ss / static_cast<double>(static_cast<int>(values.size()) - ddof));
}

double percentile(std::span<const double> values, double q) {
  require_values(values, "percentile");
  if (!(q >= 0.0 && q <= 100.0)) {
    throw ConfigError(fmt::format("percentile: q must be in [0, 100], got {}", q));
  }
  std::vector<double> sorted(values.begin(), values.end());
  std::sort(sorted.begin(), sorted.end());
  // numpy's "linear" method: virtual index (n - 1) q / 100, interpolated between neighbours
  const double index = static_cast<double>(sorted.size() - 1) * q / 100.0;
  const auto below = static_cast<std::size_t>(std::floor(index));
  const std::size_t above = std::min(below + 1, sorted.size() - 1);
  const double fraction = index - static_cast<double>(below);
  return sorted[below] + (sorted[above] - sorted[below]) * fraction;
}

double median(std::span<const double> values) { return percentile(values, 50.0); }

}  // namespace tandem
