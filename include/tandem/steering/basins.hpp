#pragma once
// Basin points: waiting positions found by MeanShift on demonstrations (paper Sec. 5, SPEC §4).

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "tandem/steering/meanshift.hpp"

namespace tandem {

/// One basin B_j with its radius R_j.
struct Basin {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  ///< B_j (m)
  double radius = 0.0;                               ///< R_j: 90th percentile member distance (m)
  int support = 0;                                   ///< waiting frames assigned to it
};

/// How basins are fitted from waiting positions.
struct BasinConfig {
  MeanShiftConfig meanshift;      ///< bandwidth 0 = estimated with meanshift.quantile
  int min_support = 10;           ///< clusters with fewer members are dropped (0.5 s at 20 Hz)
  double radius_percentile = 90;  ///< R_j is this percentile of member distances
  /// Floor on R_j (m). A scripted or very steady teleoperator waits on one exact point, which
  /// gives R_j = 0 and a reward that is zero everywhere; `tandem basins` uses 0.03.
  double min_radius = 0.0;

  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// The set of basins of a task, sorted by support (largest first).
class Basins {
 public:
  Basins() = default;
  /// Basins from explicit values (e.g. hand-placed); sorted by support. Throws ConfigError when
  /// a centre or radius is not finite or a radius is negative.
  Basins(double bandwidth, std::vector<Basin> basins);

  /// MeanShift over N x 3 waiting positions, clusters below min_support dropped. Throws
  /// DataError when the points are not N x 3 or no cluster is left.
  [[nodiscard]] static Basins fit(const PointSet& positions, const BasinConfig& config);
  /// Parses SPEC §4 JSON ({bandwidth, basins: [{center, radius, support}]}); `source` names the
  /// file in errors. Throws DataError naming the field and the expected shape.
  [[nodiscard]] static Basins from_json(const nlohmann::json& json, const std::string& source);
  /// Reads a basins JSON file; throws DataError naming the file and field.
  [[nodiscard]] static Basins load(const std::filesystem::path& path);

  /// SPEC §4 JSON.
  [[nodiscard]] nlohmann::json to_json() const;
  /// Writes the JSON atomically.
  void save(const std::filesystem::path& path) const;

  /// j = argmin_i ||x - B_i||, the active basin; -1 when there are no basins.
  [[nodiscard]] int nearest(const Eigen::Vector3d& x) const;
  /// The basins, largest support first.
  [[nodiscard]] const std::vector<Basin>& all() const { return basins_; }
  /// Basin j; throws ConfigError when out of range.
  [[nodiscard]] const Basin& at(int j) const;
  /// Number of basins.
  [[nodiscard]] int size() const { return static_cast<int>(basins_.size()); }
  /// The MeanShift bandwidth the basins were fitted with (m).
  [[nodiscard]] double bandwidth() const { return bandwidth_; }

 private:
  double bandwidth_ = 0.0;
  std::vector<Basin> basins_;
};

}  // namespace tandem
