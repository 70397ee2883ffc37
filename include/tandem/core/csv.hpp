#pragma once
// Reading CSV tables with errors that name the file, the line and what was expected.

#include <Eigen/Core>
#include <cstdint>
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

/// A CSV table of text cells, for tables that mix names and numbers (a study's results).
struct CsvRecords {
  std::string source;  ///< file name, for error messages
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  ///< one per data line, header.size() cells each
  std::vector<int> line_numbers;               ///< 1-based file line of each row

  /// Cell (row, column) as it is written.
  [[nodiscard]] const std::string& text(std::size_t row, std::size_t column) const;
  /// Cell (row, column) as a finite number; throws DataError naming the file, line and column.
  [[nodiscard]] double number(std::size_t row, std::size_t column) const;
  /// Cell (row, column) as an integer; throws DataError naming the file, line and column.
  [[nodiscard]] int integer(std::size_t row, std::size_t column) const;
  /// Cell (row, column) as a non-negative integer (a seed); throws DataError likewise.
  [[nodiscard]] std::uint64_t unsigned_integer(std::size_t row, std::size_t column) const;
};

/// Reads a CSV file whose header must be exactly `expected_header`, every data line with as many
/// cells. Blank lines are skipped. Throws DataError naming the file and line.
[[nodiscard]] CsvRecords read_csv_records(const std::filesystem::path& path,
                                          const std::vector<std::string>& expected_header);

/// Reads a CSV file whose header must be exactly `expected_header`, with at least `min_rows`
/// rows of finite numbers. Blank lines are skipped. Throws DataError naming the file and line.
[[nodiscard]] CsvTable read_csv(const std::filesystem::path& path,
                                const std::vector<std::string>& expected_header, int min_rows = 1);

/// The comma-separated fields of one line, each trimmed of blanks.
[[nodiscard]] std::vector<std::string> split_csv_line(const std::string& line);

/// A CSV line of numbers printed with 17 significant digits (round-trip exact).
[[nodiscard]] std::string csv_row(const std::vector<double>& values);

}  // namespace tandem
