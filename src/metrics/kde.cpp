#include "tandem/metrics/kde.hpp"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"

namespace tandem {

GaussianKde::GaussianKde(std::span<const double> samples)
    : samples_(samples.begin(), samples.end()) {
  if (samples_.size() < 2) {
    throw DataError(fmt::format("kde: expected at least 2 samples, got {}", samples_.size()));
  }
  for (double v : samples_) {
    if (!std::isfinite(v)) throw DataError("kde: the samples contain NaN or Inf");
  }
  factor_ = std::pow(static_cast<double>(samples_.size()), -1.0 / 5.0);
  const double sd = standard_deviation(samples_, 1);
  if (!(sd > 0.0)) throw DataError("kde: the samples have zero variance");
  kernel_stddev_ = sd * factor_;
}

double GaussianKde::operator()(double x) const {
  const double norm = 1.0 / (std::sqrt(2.0 * std::numbers::pi) * kernel_stddev_);
  double sum = 0.0;
  for (double s : samples_) {
    const double z = (x - s) / kernel_stddev_;
    sum += std::exp(-0.5 * z * z);
  }
  return norm * sum / static_cast<double>(samples_.size());
}

std::vector<double> GaussianKde::evaluate(std::span<const double> points) const {
  std::vector<double> out;
  out.reserve(points.size());
  for (double x : points) out.push_back((*this)(x));
  return out;
}

}  // namespace tandem
