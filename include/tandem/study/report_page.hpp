#pragma once
// A study's human-readable output: Markdown tables (summary.md) and an index.html that shows the
// same tables with the study's SVG plots.

#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace tandem {

/// A table with a title, a header row and rows of already formatted cells.
struct ReportTable {
  std::string title;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

/// A plot file in the study folder; `id` becomes the img element's id.
struct ReportFigure {
  std::string id;
  std::string file;
  std::string caption;
};

/// A video file in the study folder, shown with its poster image before it plays.
struct ReportVideo {
  std::string id;
  std::string file;
  std::string poster;
  std::string caption;
};

/// What a study writes besides its CSV files.
struct ReportPage {
  std::string title;
  std::string intro;                   ///< one paragraph, plain text
  std::vector<std::string> csv_files;  ///< linked from the page
  std::vector<ReportTable> tables;
  std::vector<ReportFigure> figures;
  std::vector<ReportVideo> videos{};  ///< shown above the tables
};

/// "mean (SD)" with `decimals` digits, SD with ddof 1 (0 for one value); "-" when empty.
[[nodiscard]] std::string mean_sd(std::span<const double> values, int decimals);

/// The tables as GitHub Markdown under a "# title" heading.
[[nodiscard]] std::string report_markdown(const ReportPage& page);

/// A standalone HTML page with every video, the tables and every figure as an img.
[[nodiscard]] std::string report_html(const ReportPage& page);

/// Writes summary.md and index.html into `dir`, each atomically.
void write_report_page(const std::filesystem::path& dir, const ReportPage& page);

}  // namespace tandem
