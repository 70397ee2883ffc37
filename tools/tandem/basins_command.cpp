#include <fmt/format.h>

#include <iostream>

#include "commands.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/steering/basins.hpp"
#include "tandem/steering/waiting_frames.hpp"
#ifdef TANDEM_WITH_HDF5
#include "tandem/data/dataset.hpp"
#endif

namespace tandem::cli {

namespace {

#ifdef TANDEM_WITH_HDF5
// Every frame of every demo where the robot stood still long enough (SPEC §4).
Eigen::MatrixXd waiting_positions(const std::string& file, const WaitingConfig& config) {
  const Dataset dataset(file);
  std::vector<Eigen::Vector3d> points;
  for (const std::string& demo : dataset.demos()) {
    const EpisodeRecord e = dataset.read(demo);
    const auto it = e.obs.find("eef_pos");
    if (it == e.obs.end() || it->second.cols() != 3) {
      throw DataError(fmt::format("{}: /data/{} has no N x 3 obs/eef_pos", file, demo));
    }
    const Eigen::MatrixXd pos = it->second.cast<double>();
    const Eigen::VectorXd t = Eigen::Map<const Eigen::VectorXd>(
        e.timestamps.data(), static_cast<Eigen::Index>(e.timestamps.size()));
    for (const int i : waiting_frames(t, pos, config)) points.emplace_back(pos.row(i).transpose());
  }
  Eigen::MatrixXd out(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = points[i];
  return out;
}
#else
Eigen::MatrixXd waiting_positions(const std::string&, const WaitingConfig&) {
  throw ConfigError("basins --dataset needs tandem built with HDF5 (TANDEM_WITH_HDF5)");
}
#endif

}  // namespace

void add_basins_command(CLI::App& app) {
  struct Options {
    std::string points;
    std::string dataset;
    std::string out;
    WaitingConfig waiting;
    BasinConfig config;
  };
  auto options = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("basins", "Fit basins (MeanShift) to waiting positions");
  CLI::Option* points =
      cmd->add_option("--points", options->points, "CSV of waiting positions, header x,y,z");
#ifdef TANDEM_WITH_HDF5
  CLI::Option* dataset = cmd->add_option(
      "--dataset", options->dataset,
      "demonstrations (.h5): the end-effector positions of their waiting stretches");
  points->excludes(dataset);
  cmd->add_option("--wait-speed", options->waiting.max_speed,
                  "with --dataset: v_wait, slower than this (m/s) is still")
      ->capture_default_str();
  cmd->add_option("--wait-duration", options->waiting.min_duration,
                  "with --dataset: t_wait, still for at least this long (s)")
      ->capture_default_str();
#endif
  cmd->add_option("--out", options->out, "basins JSON to write")->required();
  cmd->add_option("--bandwidth", options->config.meanshift.bandwidth,
                  "MeanShift bandwidth in metres (default: estimated)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--quantile", options->config.meanshift.quantile,
                  "quantile for the bandwidth estimate")
      ->capture_default_str();
  cmd->add_option("--min-support", options->config.min_support, "drop clusters with fewer members")
      ->capture_default_str();
  options->config.min_radius = 0.03;
  cmd->add_option("--min-radius", options->config.min_radius,
                  "floor on each basin radius R_j in metres (0: the percentile alone)")
      ->capture_default_str();
  cmd->add_flag("--bin-seeding", options->config.meanshift.bin_seeding,
                "seed MeanShift from grid bins instead of every point");
  cmd->callback([options] {
    Eigen::MatrixXd positions;
    std::string source = options->points;
    if (!options->points.empty()) {
      positions = read_csv(options->points, {"x", "y", "z"}, 1).values;
    } else if (!options->dataset.empty()) {
      positions = waiting_positions(options->dataset, options->waiting);
      source = options->dataset;
    } else {
      throw ConfigError("basins: give --points waiting.csv or --dataset demos.h5");
    }
    const Basins basins = Basins::fit(positions, options->config);
    basins.save(options->out);
    fmt::print("{} basins (bandwidth {:.4f} m) from {} points -> {}\n", basins.size(),
               basins.bandwidth(), positions.rows(), options->out);
    for (const Basin& b : basins.all()) {
      fmt::print("  centre [{:.4f}, {:.4f}, {:.4f}]  radius {:.4f} m  support {}\n", b.center.x(),
                 b.center.y(), b.center.z(), b.radius, b.support);
    }
  });
}

}  // namespace tandem::cli
