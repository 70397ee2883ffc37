#include <fmt/format.h>

#include "commands.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/metrics/path.hpp"

namespace tandem::cli {

void add_drift_command(CLI::App& app) {
  auto trajectory = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("drift", "Path length (waiting drift) of a trajectory, in m");
  cmd->add_option("--trajectory", *trajectory, "CSV with header t,x,y,z")->required();
  cmd->callback([trajectory] {
    const CsvTable table = read_csv(*trajectory, {"t", "x", "y", "z"}, 2);
    table.require_strictly_increasing("t");
    fmt::print("{:.9g}\n", path_length(table.values.rightCols(3)));
  });
}

}  // namespace tandem::cli
