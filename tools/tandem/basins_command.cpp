#include <fmt/format.h>

#include <iostream>

#include "commands.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/steering/basins.hpp"

namespace tandem::cli {

void add_basins_command(CLI::App& app) {
  struct Options {
    std::string points;
    std::string out;
    BasinConfig config;
  };
  auto options = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("basins", "Fit basins (MeanShift) to waiting positions");
  cmd->add_option("--points", options->points, "CSV of waiting positions, header x,y,z")
      ->required();
  cmd->add_option("--out", options->out, "basins JSON to write")->required();
  cmd->add_option("--bandwidth", options->config.meanshift.bandwidth,
                  "MeanShift bandwidth in metres (default: estimated)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--quantile", options->config.meanshift.quantile,
                  "quantile for the bandwidth estimate")
      ->capture_default_str();
  cmd->add_option("--min-support", options->config.min_support, "drop clusters with fewer members")
      ->capture_default_str();
  cmd->add_flag("--bin-seeding", options->config.meanshift.bin_seeding,
                "seed MeanShift from grid bins instead of every point");
  cmd->callback([options] {
    const CsvTable table = read_csv(options->points, {"x", "y", "z"}, 1);
    const Basins basins = Basins::fit(table.values, options->config);
    basins.save(options->out);
    fmt::print("{} basins (bandwidth {:.4f} m) from {} points -> {}\n", basins.size(),
               basins.bandwidth(), table.values.rows(), options->out);
    for (const Basin& b : basins.all()) {
      fmt::print("  centre [{:.4f}, {:.4f}, {:.4f}]  radius {:.4f} m  support {}\n", b.center.x(),
                 b.center.y(), b.center.z(), b.radius, b.support);
    }
  });
}

}  // namespace tandem::cli
