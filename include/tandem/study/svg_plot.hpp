#pragma once
// Plots for study reports as standalone SVG (no plotting library in Debian fits a C++ tool).

#include <string>
#include <vector>

namespace tandem {

/// `text` with <, >, & and " as entities: safe in XML or HTML text and attribute values.
[[nodiscard]] std::string xml_escape(const std::string& text);

/// One coloured series of a grouped bar chart: a mean and SD per group.
struct BarSeries {
  std::string name;
  std::vector<double> mean;
  std::vector<double> sd;  ///< error bar half-heights; empty: none
};

/// A series from raw values per group: each group's mean and SD (ddof 1; 0 for one value, and
/// mean 0 for none).
[[nodiscard]] BarSeries bar_series(std::string name,
                                   const std::vector<std::vector<double>>& values_per_group);

/// Bars grouped along x (e.g. one group per T_a, one bar per condition; a "\n" in a group's name
/// breaks its label) with SD error bars and a legend; `id` becomes the svg element's id (the
/// report's DOM check looks for it). Throws ConfigError when a series has another number of values
/// than there are groups.
[[nodiscard]] std::string grouped_bar_svg(const std::string& id, const std::string& title,
                                          const std::string& y_label,
                                          const std::vector<std::string>& groups,
                                          const std::vector<BarSeries>& series);

/// One box of a box plot: quartiles and whisker ends (e.g. from box_stats()).
struct BoxGroup {
  std::string name;
  double whisker_low = 0.0;
  double q1 = 0.0;
  double median = 0.0;
  double q3 = 0.0;
  double whisker_high = 0.0;
};

/// Quartiles by numpy.percentile's linear rule, whiskers at the furthest samples within 1.5 IQR
/// of the box (matplotlib's boxplot). Throws ConfigError for no samples.
[[nodiscard]] BoxGroup box_group(std::string name, std::vector<double> samples);

/// A box per group (median line, inter-quartile box, whiskers), y from 0. Throws ConfigError when
/// a box's values are out of order.
[[nodiscard]] std::string box_plot_svg(const std::string& id, const std::string& title,
                                       const std::string& y_label,
                                       const std::vector<BoxGroup>& groups);

/// One curve of a line plot.
struct LineSeries {
  std::string name;
  std::vector<double> x;
  std::vector<double> y;
};

/// Curves over a shared x range (e.g. KDE densities), y from 0, with a legend. Throws
/// ConfigError when a series has unequal x and y lengths, fewer than 2 points or a non-finite one.
[[nodiscard]] std::string line_plot_svg(const std::string& id, const std::string& title,
                                        const std::string& x_label, const std::string& y_label,
                                        const std::vector<LineSeries>& series);

/// One colour of points in a scatter plot.
struct ScatterSeries {
  std::string name;
  std::vector<double> x;
  std::vector<double> y;
};

/// A dashed rectangle in a scatter plot (e.g. the training range).
struct PlotRegion {
  std::string name;
  double x_low = 0.0;
  double x_high = 0.0;
  double y_low = 0.0;
  double y_high = 0.0;
};

/// Points over the x range of the points and regions, y from 0, with a legend. Throws
/// ConfigError when a series has unequal x and y lengths or a non-finite point, or a region is
/// reversed.
[[nodiscard]] std::string scatter_plot_svg(const std::string& id, const std::string& title,
                                           const std::string& x_label, const std::string& y_label,
                                           const std::vector<ScatterSeries>& series,
                                           const std::vector<PlotRegion>& regions = {});

}  // namespace tandem
