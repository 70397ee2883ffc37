#pragma once
// Per-dimension normalisation statistics of a training set, saved with a checkpoint (SPEC §2).

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace tandem {

/// How a dimension is mapped to the network's space.
enum class NormalizationMode {
  kZScore,    ///< (x - mean) / std
  kQuantile,  ///< (x - q01) / (q99 - q01 + 1e-6) * 2 - 1, openpi's pi0.5 choice
};

/// Parses "zscore" or "quantile"; throws ConfigError naming `field` otherwise.
[[nodiscard]] NormalizationMode parse_normalization(const std::string& text,
                                                    const std::string& field);
/// "zscore" or "quantile".
[[nodiscard]] std::string to_string(NormalizationMode mode);

/// Fitted statistics for D dimensions and the map between raw and normalised values.
class Normalizer {
 public:
  Normalizer() = default;
  /// Fits on the rows of `samples` (N x D, N >= 1): mean, std (ddof 0), q01 and q99 with numpy's
  /// linear percentile. Throws DataError naming `what` for an empty or non-finite sample.
  static Normalizer fit(const Eigen::MatrixXd& samples, NormalizationMode mode,
                        const std::string& what);
  /// Number of dimensions.
  [[nodiscard]] int dims() const { return static_cast<int>(mean_.size()); }
  [[nodiscard]] NormalizationMode mode() const { return mode_; }
  /// Normalises a row vector of D values (or several rows of a chunk of D columns).
  [[nodiscard]] Eigen::MatrixXd normalize(const Eigen::MatrixXd& raw) const;
  /// The inverse of normalize().
  [[nodiscard]] Eigen::MatrixXd unnormalize(const Eigen::MatrixXd& normalized) const;
  [[nodiscard]] const Eigen::VectorXd& mean() const { return mean_; }
  [[nodiscard]] const Eigen::VectorXd& std() const { return std_; }
  [[nodiscard]] const Eigen::VectorXd& q01() const { return q01_; }
  [[nodiscard]] const Eigen::VectorXd& q99() const { return q99_; }
  /// {"mode", "mean", "std", "q01", "q99"}.
  [[nodiscard]] nlohmann::json to_json() const;
  /// Reads to_json()'s layout; throws DataError naming `what` when a field is missing or the
  /// lengths differ from `expected_dims` (pass -1 to accept any).
  static Normalizer from_json(const nlohmann::json& j, int expected_dims, const std::string& what);

 private:
  void derive_scale();

  NormalizationMode mode_ = NormalizationMode::kZScore;
  Eigen::VectorXd mean_, std_, q01_, q99_;
  Eigen::VectorXd offset_, scale_;  // normalized = (raw - offset) * scale + shift
  double shift_ = 0.0;
};

}  // namespace tandem
