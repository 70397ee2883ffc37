#pragma once
// Reading numeric CSV tables with errors that name the file, the line and what was expected.

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace tandem {

/// A numeric table read from CSV: one row per data line, columns in header order.
struct CsvTable {
  std::string source;  ///< file name, for error messages
  std::vector<std::string> header;
  Eigen::MatrixXd values;         ///< rows x columns, every entry finite
  std::vector<int> line_numbers;  ///< 1-based file line of each row

  /// The column named `name`; throws DataError naming the file when it is absent.
  [[nodiscard]] Eigen::VectorXd column(const std::string& name) const;
  /// Throws DataError naming the offending line unless `name` increases strictly down the rows.
  void require_strictly_increasing(const std::string& name) const;
};

/// Reads a CSV file whose header must be exactly `expected_header`, with at least `min_rows`
/// rows of finite numbers. Blank lines are skipped. Throws DataError naming the file and line.
[[nodiscard]] CsvTable read_csv(const std::filesystem::path& path,
                                const std::vector<std::string>& expected_header, int min_rows = 1);

/// A CSV line of numbers printed with 17 significant digits (round-trip exact).
[[nodiscard]] std::string csv_row(const std::vector<double>& values);

}  // namespace tandem
