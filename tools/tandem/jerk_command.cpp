#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.hpp"
#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/metrics/jerk.hpp"

namespace tandem::cli {

void add_jerk_command(CLI::App& app) {
  struct Options {
    std::string trajectory;
    std::string out;
  };
  auto options = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("jerk", "Per-sample jerk of an end-effector trajectory");
  cmd->add_option("--trajectory", options->trajectory, "CSV with header t,x,y,z")->required();
  cmd->add_option("--out", options->out, "CSV of t,jerk for the interior samples");
  cmd->callback([options] {
    const CsvTable table = read_csv(options->trajectory, {"t", "x", "y", "z"}, 7);
    table.require_strictly_increasing("t");
    JerkSeries series;
    try {
      series = jerk(table.values.rightCols(3), table.column("t"));
    } catch (const DataError& e) {
      throw DataError(fmt::format("{}: {}", options->trajectory, e.what()));
    }
    if (!options->out.empty()) {
      std::string csv = "t,jerk\n";
      for (Eigen::Index i = 0; i < series.magnitude.size(); ++i) {
        csv += csv_row({series.timestamps[i], series.magnitude[i]}) + "\n";
      }
      write_file_atomic(options->out, csv);
    }
    const std::span<const double> values(series.magnitude.data(),
                                         static_cast<std::size_t>(series.magnitude.size()));
    const nlohmann::json summary = {{"median", median(values)},
                                    {"mean", mean(values)},
                                    {"p90", percentile(values, 90.0)},
                                    {"n", values.size()}};
    std::cout << summary.dump() << "\n";
  });
}

}  // namespace tandem::cli
