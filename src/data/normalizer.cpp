#include "tandem/data/normalizer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"

namespace tandem {

NormalizationMode parse_normalization(const std::string& text, const std::string& field) {
  if (text == "zscore") return NormalizationMode::kZScore;
  if (text == "quantile") return NormalizationMode::kQuantile;
  throw ConfigError(fmt::format("{} must be \"zscore\" or \"quantile\", got \"{}\"", field, text));
}

std::string to_string(NormalizationMode mode) {
  return mode == NormalizationMode::kZScore ? "zscore" : "quantile";
}

Normalizer Normalizer::fit(const Eigen::MatrixXd& samples, NormalizationMode mode,
                           const std::string& what) {
  if (samples.rows() == 0 || samples.cols() == 0) {
    throw DataError(
        fmt::format("{}: cannot fit normalisation statistics on an empty sample ({} x {})", what,
                    samples.rows(), samples.cols()));
  }
  if (!samples.allFinite()) {
    throw DataError(fmt::format("{}: the training data holds NaN or Inf values", what));
  }
  Normalizer n;
  n.mode_ = mode;
  const Eigen::Index d = samples.cols();
  n.mean_.resize(d);
  n.std_.resize(d);
  n.q01_.resize(d);
  n.q99_.resize(d);
  std::vector<double> column(static_cast<std::size_t>(samples.rows()));
  for (Eigen::Index c = 0; c < d; ++c) {
    for (Eigen::Index r = 0; r < samples.rows(); ++r)
      column[static_cast<std::size_t>(r)] = samples(r, c);
    n.mean_[c] = tandem::mean(column);
    n.std_[c] = column.size() > 1 ? standard_deviation(column, 0) : 0.0;
    n.q01_[c] = percentile(column, 1.0);
    n.q99_[c] = percentile(column, 99.0);
  }
  n.derive_scale();
  return n;
}

void Normalizer::derive_scale() {
  const Eigen::Index d = mean_.size();
  offset_.resize(d);
  scale_.resize(d);
  for (Eigen::Index c = 0; c < d; ++c) {
    if (mode_ == NormalizationMode::kZScore) {
      // a constant dimension (the fixed gripper orientation) passes through centred, unscaled
      offset_[c] = mean_[c];
      scale_[c] = std_[c] < 1e-6 ? 1.0 : 1.0 / std_[c];
    } else {
      offset_[c] = q01_[c];
      scale_[c] = 2.0 / (q99_[c] - q01_[c] + 1e-6);
    }
  }
  shift_ = mode_ == NormalizationMode::kZScore ? 0.0 : -1.0;
}

Eigen::MatrixXd Normalizer::normalize(const Eigen::MatrixXd& raw) const {
  if (raw.cols() != dims()) {
    throw DataError(
        fmt::format("normalizer: expected rows of {} values, got {}", dims(), raw.cols()));
  }
  return ((raw.rowwise() - offset_.transpose()).array().rowwise() * scale_.transpose().array() +
          shift_)
      .matrix();
}

Eigen::MatrixXd Normalizer::unnormalize(const Eigen::MatrixXd& normalized) const {
  if (normalized.cols() != dims()) {
    throw DataError(
        fmt::format("normalizer: expected rows of {} values, got {}", dims(), normalized.cols()));
  }
  return (
      ((normalized.array() - shift_).rowwise() / scale_.transpose().array()).matrix().rowwise() +
      offset_.transpose());
}

namespace {

std::vector<double> to_vector(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

Eigen::VectorXd read_vector(const nlohmann::json& j, const char* key, int expected,
                            const std::string& what) {
  if (!j.contains(key) || !j[key].is_array()) {
    throw DataError(
        fmt::format("{}: normalisation field \"{}\" is missing or not a list", what, key));
  }
  std::vector<double> values;
  for (const nlohmann::json& v : j[key]) {
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      throw DataError(
          fmt::format("{}: normalisation field \"{}\" must hold finite numbers", what, key));
    }
    values.push_back(v.get<double>());
  }
  if (expected >= 0 && static_cast<int>(values.size()) != expected) {
    throw DataError(fmt::format("{}: normalisation field \"{}\" has {} values, expected {}", what,
                                key, values.size(), expected));
  }
  return Eigen::Map<const Eigen::VectorXd>(values.data(), static_cast<Eigen::Index>(values.size()));
}

}  // namespace

nlohmann::json Normalizer::to_json() const {
  return {{"mode", to_string(mode_)},
          {"mean", to_vector(mean_)},
          {"std", to_vector(std_)},
          {"q01", to_vector(q01_)},
          {"q99", to_vector(q99_)}};
}

Normalizer Normalizer::from_json(const nlohmann::json& j, int expected_dims,
                                 const std::string& what) {
  if (!j.is_object() || !j.contains("mode") || !j["mode"].is_string()) {
    throw DataError(fmt::format("{}: normalisation statistics need a \"mode\" string", what));
  }
  Normalizer n;
  n.mode_ = parse_normalization(j["mode"].get<std::string>(), what + ".mode");
  n.mean_ = read_vector(j, "mean", expected_dims, what);
  const int d = static_cast<int>(n.mean_.size());
  n.std_ = read_vector(j, "std", d, what);
  n.q01_ = read_vector(j, "q01", d, what);
  n.q99_ = read_vector(j, "q99", d, what);
  n.derive_scale();
  return n;
}

}  // namespace tandem
