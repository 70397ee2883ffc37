#include "tandem/core/csv.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

std::string trim(const std::string& s) {
  const auto begin = s.find_first_not_of(" \t\r");
  if (begin == std::string::npos) return "";
  const auto end = s.find_last_not_of(" \t\r");
  return s.substr(begin, end - begin + 1);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> fields;
  std::stringstream stream(line);
  std::string field;
  while (std::getline(stream, field, ',')) fields.push_back(trim(field));
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

}  // namespace

Eigen::VectorXd CsvTable::column(const std::string& name) const {
  for (std::size_t c = 0; c < header.size(); ++c) {
    if (header[c] == name) return values.col(static_cast<Eigen::Index>(c));
  }
  throw DataError(
      fmt::format("{}: no column '{}' (header: {})", source, name, fmt::join(header, ",")));
}

void CsvTable::require_strictly_increasing(const std::string& name) const {
  const Eigen::VectorXd v = column(name);
  for (Eigen::Index i = 1; i < v.size(); ++i) {
    if (!(v[i] > v[i - 1])) {
      throw DataError(fmt::format(
          "{}:{}: column '{}' must increase strictly (timestamps sorted, no repeats), got {} "
          "after {}",
          source, line_numbers[static_cast<std::size_t>(i)], name, v[i], v[i - 1]));
    }
  }
}

CsvTable read_csv(const std::filesystem::path& path,
                  const std::vector<std::string>& expected_header, int min_rows) {
  CsvTable table;
  table.source = path.string();
  std::ifstream in(path);
  if (!in) throw DataError(fmt::format("{}: cannot open file", table.source));

  const std::string expected = fmt::format("{}", fmt::join(expected_header, ","));
  std::string line;
  int line_number = 0;
  bool have_header = false;
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    ++line_number;
    if (trim(line).empty()) continue;
    const std::vector<std::string> fields = split(line);
    if (!have_header) {
      if (fields != expected_header) {
        throw DataError(fmt::format("{}:{}: expected the header '{}', got '{}'", table.source,
                                    line_number, expected, trim(line)));
      }
      table.header = fields;
      have_header = true;
      continue;
    }
    if (fields.size() != expected_header.size()) {
      throw DataError(fmt::format("{}:{}: expected {} comma-separated numbers ({}), got {} fields",
                                  table.source, line_number, expected_header.size(), expected,
                                  fields.size()));
    }
    std::vector<double> row;
    row.reserve(fields.size());
    for (std::size_t c = 0; c < fields.size(); ++c) {
      const std::string& f = fields[c];
      double value = 0.0;
      const auto [end, ec] = std::from_chars(f.data(), f.data() + f.size(), value);
      if (ec != std::errc() || end != f.data() + f.size()) {
        throw DataError(fmt::format("{}:{}: column '{}': expected a number, got '{}'", table.source,
                                    line_number, expected_header[c], f));
      }
      if (!std::isfinite(value)) {
        throw DataError(fmt::format("{}:{}: column '{}': expected a finite number, got '{}'",
                                    table.source, line_number, expected_header[c], f));
      }
      row.push_back(value);
    }
    rows.push_back(std::move(row));
    table.line_numbers.push_back(line_number);
  }
  if (!have_header) {
    throw DataError(
        fmt::format("{}: empty file, expected the header '{}'", table.source, expected));
  }
  if (static_cast<int>(rows.size()) < min_rows) {
    throw DataError(fmt::format("{}: expected at least {} data rows, got {}", table.source,
                                min_rows, rows.size()));
  }
  table.values.resize(static_cast<Eigen::Index>(rows.size()),
                      static_cast<Eigen::Index>(expected_header.size()));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    for (std::size_t c = 0; c < rows[r].size(); ++c) {
      table.values(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = rows[r][c];
    }
  }
  return table;
}

std::string csv_row(const std::vector<double>& values) {
  std::string line;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (i > 0) line += ',';
    line += fmt::format("{:.17g}", values[i]);
  }
  return line;
}

}  // namespace tandem
