#include "tandem/core/csv.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <type_traits>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

std::string trim(const std::string& s) {
  const auto begin = s.find_first_not_of(" \t\r");
  if (begin == std::string::npos) return "";
  const auto end = s.find_last_not_of(" \t\r");
  return s.substr(begin, end - begin + 1);
}

}  // namespace

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> fields;
  std::stringstream stream(line);
  std::string field;
  while (std::getline(stream, field, ',')) fields.push_back(trim(field));
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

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

CsvRecords read_csv_records(const std::filesystem::path& path,
                            const std::vector<std::string>& expected_header) {
  CsvRecords table;
  table.source = path.string();
  std::ifstream in(path);
  if (!in) throw DataError(fmt::format("{}: cannot open file", table.source));

  const std::string expected = fmt::format("{}", fmt::join(expected_header, ","));
  std::string line;
  int line_number = 0;
  bool have_header = false;
  while (std::getline(in, line)) {
    ++line_number;
    if (trim(line).empty()) continue;
    std::vector<std::string> fields = split_csv_line(line);
    if (!have_header) {
      if (fields != expected_header) {
        throw DataError(fmt::format("{}:{}: expected the header '{}', got '{}'", table.source,
                                    line_number, expected, trim(line)));
      }
      table.header = std::move(fields);
      have_header = true;
      continue;
    }
    if (fields.size() != expected_header.size()) {
      throw DataError(fmt::format("{}:{}: expected {} comma-separated fields ({}), got {}",
                                  table.source, line_number, expected_header.size(), expected,
                                  fields.size()));
    }
    table.rows.push_back(std::move(fields));
    table.line_numbers.push_back(line_number);
  }
  if (!have_header) {
    throw DataError(
        fmt::format("{}: empty file, expected the header '{}'", table.source, expected));
  }
  return table;
}

const std::string& CsvRecords::text(std::size_t row, std::size_t column) const {
  return rows.at(row).at(column);
}

namespace {

template <class T>
T parse_cell(const CsvRecords& table, std::size_t row, std::size_t column, const char* what) {
  const std::string& f = table.text(row, column);
  T value{};
  const auto [end, ec] = std::from_chars(f.data(), f.data() + f.size(), value);
  bool ok = ec == std::errc() && end == f.data() + f.size() && !f.empty();
  if constexpr (std::is_floating_point_v<T>) {
    if (ok && !std::isfinite(value)) what = "a finite number";
    ok = ok && std::isfinite(value);
  }
  if (!ok) {
    throw DataError(fmt::format("{}:{}: column '{}': expected {}, got '{}'", table.source,
                                table.line_numbers.at(row), table.header.at(column), what, f));
  }
  return value;
}

}  // namespace

double CsvRecords::number(std::size_t row, std::size_t column) const {
  return parse_cell<double>(*this, row, column, "a number");
}

int CsvRecords::integer(std::size_t row, std::size_t column) const {
  return parse_cell<int>(*this, row, column, "an integer");
}

std::uint64_t CsvRecords::unsigned_integer(std::size_t row, std::size_t column) const {
  return parse_cell<std::uint64_t>(*this, row, column, "a non-negative integer");
}

CsvTable read_csv(const std::filesystem::path& path,
                  const std::vector<std::string>& expected_header, int min_rows) {
  const CsvRecords records = read_csv_records(path, expected_header);
  CsvTable table{records.source, records.header, {}, records.line_numbers};
  table.values.resize(static_cast<Eigen::Index>(records.rows.size()),
                      static_cast<Eigen::Index>(expected_header.size()));
  for (std::size_t r = 0; r < records.rows.size(); ++r) {
    for (std::size_t c = 0; c < expected_header.size(); ++c) {
      table.values(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) =
          records.number(r, c);
    }
  }
  if (static_cast<int>(records.rows.size()) < min_rows) {
    throw DataError(fmt::format("{}: expected at least {} data rows, got {}", records.source,
                                min_rows, records.rows.size()));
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
