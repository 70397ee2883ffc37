#include "tandem/steering/basins.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"

namespace tandem {

void BasinConfig::validate() const {
  meanshift.validate();
  if (min_support < 1) {
    throw ConfigError(fmt::format("basins.min_support must be >= 1, got {}", min_support));
  }
  if (!(radius_percentile >= 0.0 && radius_percentile <= 100.0)) {
    throw ConfigError(
        fmt::format("basins.radius_percentile must be in [0, 100], got {}", radius_percentile));
  }
  if (!std::isfinite(min_radius) || min_radius < 0.0) {
    throw ConfigError(fmt::format("basins.min_radius must be >= 0 m, got {}", min_radius));
  }
}

Basins::Basins(double bandwidth, std::vector<Basin> basins)
    : bandwidth_(bandwidth), basins_(std::move(basins)) {
  for (std::size_t j = 0; j < basins_.size(); ++j) {
    const Basin& b = basins_[j];
    if (!b.center.allFinite() || !std::isfinite(b.radius) || b.radius < 0.0) {
      throw ConfigError(fmt::format(
          "basin {}: centre must be finite and radius >= 0, got radius {}", j, b.radius));
    }
  }
  std::stable_sort(basins_.begin(), basins_.end(),
                   [](const Basin& a, const Basin& b) { return a.support > b.support; });
}

Basins Basins::fit(const PointSet& positions, const BasinConfig& config) {
  config.validate();
  if (positions.cols() != 3) {
    throw DataError(fmt::format("basins: expected N x 3 waiting positions, got {} x {}",
                                positions.rows(), positions.cols()));
  }
  const MeanShiftResult clusters = mean_shift(positions, config.meanshift);
  std::vector<std::vector<double>> member_distances(
      static_cast<std::size_t>(clusters.centers.rows()));
  for (Eigen::Index i = 0; i < positions.rows(); ++i) {
    const int label = clusters.labels[static_cast<std::size_t>(i)];
    member_distances[static_cast<std::size_t>(label)].push_back(
        (positions.row(i) - clusters.centers.row(label)).norm());
  }
  std::vector<Basin> basins;
  for (Eigen::Index c = 0; c < clusters.centers.rows(); ++c) {
    const auto& distances = member_distances[static_cast<std::size_t>(c)];
    if (static_cast<int>(distances.size()) < config.min_support) continue;
    basins.push_back({clusters.centers.row(c).transpose(),
                      std::max(config.min_radius, percentile(distances, config.radius_percentile)),
                      static_cast<int>(distances.size())});
  }
  if (basins.empty()) {
    throw DataError(fmt::format(
        "basins: MeanShift found {} clusters, none with at least min_support = {} members; "
        "lower --min-support or give more waiting frames",
        clusters.centers.rows(), config.min_support));
  }
  return Basins(clusters.bandwidth, std::move(basins));
}

namespace {

double number_field(const nlohmann::json& object, const char* key, const std::string& where) {
  if (!object.contains(key) || !object[key].is_number()) {
    throw DataError(fmt::format("{}: field '{}' must be a number", where, key));
  }
  const double v = object[key].get<double>();
  if (!std::isfinite(v)) throw DataError(fmt::format("{}: field '{}' must be finite", where, key));
  return v;
}

}  // namespace

Basins Basins::from_json(const nlohmann::json& json, const std::string& source) {
  if (!json.is_object()) {
    throw DataError(
        fmt::format("{}: expected a JSON object with 'bandwidth' and 'basins'", source));
  }
  const double bandwidth = number_field(json, "bandwidth", source);
  if (!json.contains("basins") || !json["basins"].is_array()) {
    throw DataError(fmt::format(
        "{}: field 'basins' must be a list of {{center: [x, y, z], radius, support}}", source));
  }
  std::vector<Basin> basins;
  for (std::size_t j = 0; j < json["basins"].size(); ++j) {
    const nlohmann::json& entry = json["basins"][j];
    const std::string where = fmt::format("{}: basins[{}]", source, j);
    if (!entry.is_object()) {
      throw DataError(fmt::format("{}: expected an object {{center, radius, support}}", where));
    }
    Basin b;
    const auto& center = entry.contains("center") ? entry["center"] : nlohmann::json();
    if (!center.is_array() || center.size() != 3 ||
        !std::all_of(center.begin(), center.end(), [](const auto& v) { return v.is_number(); })) {
      throw DataError(
          fmt::format("{}: field 'center' must be a list of 3 numbers [x, y, z]", where));
    }
    for (int d = 0; d < 3; ++d) b.center[d] = center[static_cast<std::size_t>(d)].get<double>();
    if (!b.center.allFinite())
      throw DataError(fmt::format("{}: field 'center' must be finite", where));
    b.radius = number_field(entry, "radius", where);
    if (b.radius < 0.0) throw DataError(fmt::format("{}: field 'radius' must be >= 0", where));
    if (!entry.contains("support") || !entry["support"].is_number_integer() ||
        entry["support"].get<long long>() < 0 ||
        entry["support"].get<long long>() > std::numeric_limits<int>::max()) {
      throw DataError(fmt::format("{}: field 'support' must be a non-negative integer", where));
    }
    b.support = entry["support"].get<int>();
    basins.push_back(b);
  }
  return Basins(bandwidth, std::move(basins));
}

Basins Basins::load(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw DataError(fmt::format("{}: cannot open basins file", path.string()));
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw DataError(fmt::format("{}: not valid JSON ({})", path.string(), e.what()));
  }
  return from_json(json, path.string());
}

nlohmann::json Basins::to_json() const {
  nlohmann::json list = nlohmann::json::array();
  for (const Basin& b : basins_) {
    list.push_back({{"center", {b.center.x(), b.center.y(), b.center.z()}},
                    {"radius", b.radius},
                    {"support", b.support}});
  }
  return {{"bandwidth", bandwidth_}, {"basins", list}};
}

void Basins::save(const std::filesystem::path& path) const {
  write_file_atomic(path, to_json().dump(2) + "\n");
}

int Basins::nearest(const Eigen::Vector3d& x) const {
  int best = -1;
  double best_distance = std::numeric_limits<double>::infinity();
  for (int j = 0; j < size(); ++j) {
    const double d = (x - basins_[static_cast<std::size_t>(j)].center).norm();
    if (d < best_distance) {
      best_distance = d;
      best = j;
    }
  }
  return best;
}

const Basin& Basins::at(int j) const {
  if (j < 0 || j >= size()) {
    throw ConfigError(fmt::format("basin index {} out of range 0..{}", j, size() - 1));
  }
  return basins_[static_cast<std::size_t>(j)];
}

}  // namespace tandem
