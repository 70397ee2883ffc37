#pragma once
// Plots for study reports as standalone SVG (no plotting library in Debian fits a C++ tool).

#include <string>
#include <vector>

namespace tandem {

/// One coloured series of a grouped bar chart: a mean and SD per group.
struct BarSeries {
  std::string name;
  std::vector<double> mean;
  std::vector<double> sd;  ///< error bar half-heights; empty: none
};

/// Bars grouped along x (e.g. one group per T_a, one bar per condition) with SD error bars and a
/// legend; `id` becomes the svg element's id (the report's DOM check looks for it). Throws
/// ConfigError when a series has another number of values than there are groups.
[[nodiscard]] std::string grouped_bar_svg(const std::string& id, const std::string& title,
                                          const std::string& y_label,
                                          const std::vector<std::string>& groups,
                                          const std::vector<BarSeries>& series);

}  // namespace tandem
