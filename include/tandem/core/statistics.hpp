#pragma once
// Summary statistics with numpy's definitions.

#include <span>

namespace tandem {

/// Arithmetic mean; throws DataError for an empty sample.
[[nodiscard]] double mean(std::span<const double> values);
/// Standard deviation with `ddof` delta degrees of freedom (numpy.std); throws DataError when
/// there are no more than ddof values.
[[nodiscard]] double standard_deviation(std::span<const double> values, int ddof = 1);
/// numpy.percentile(values, q) with the default linear interpolation, q in [0, 100]; throws
/// DataError for an empty sample and ConfigError for q out of range.
[[nodiscard]] double percentile(std::span<const double> values, double q);
/// numpy.median.
[[nodiscard]] double median(std::span<const double> values);

}  // namespace tandem
