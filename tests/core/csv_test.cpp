#include "tandem/core/csv.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "oracle.hpp"
#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"

namespace tandem {
namespace {

std::string write(const std::string& name, const std::string& content) {
  const std::string path = test::temp_dir() + "/" + name;
  std::ofstream(path) << content;
  return path;
}

std::string error_of(const std::string& path, const std::vector<std::string>& header,
                     int min_rows = 1) {
  try {
    (void)read_csv(path, header, min_rows);
  } catch (const DataError& e) {
    return e.what();
  }
  return "no error";
}

TEST(Csv, ReadsNumbersWithLineNumbers) {
  const std::string path = write("ok.csv", "x,y,z\n1,2,3\n\n4.5, -6e-3 ,7\n");
  const CsvTable t = read_csv(path, {"x", "y", "z"});
  ASSERT_EQ(t.values.rows(), 2);
  EXPECT_DOUBLE_EQ(t.values(1, 1), -6e-3);
  EXPECT_EQ(t.line_numbers, (std::vector<int>{2, 4}));
  EXPECT_DOUBLE_EQ(t.column("z")[1], 7.0);
}

TEST(Csv, ErrorsNameFileLineAndExpectation) {
  const std::string header = write("h.csv", "a,b,c\n1,2,3\n");
  EXPECT_EQ(error_of(header, {"x", "y", "z"}),
            header + ":1: expected the header 'x,y,z', got 'a,b,c'");
  const std::string word = write("w.csv", "x,y,z\n1,2,3\n1,two,3\n");
  EXPECT_EQ(error_of(word, {"x", "y", "z"}), word + ":3: column 'y': expected a number, got 'two'");
  const std::string nan = write("n.csv", "x,y,z\n1,2,nan\n");
  EXPECT_EQ(error_of(nan, {"x", "y", "z"}),
            nan + ":2: column 'z': expected a finite number, got 'nan'");
  const std::string fields = write("f.csv", "x,y,z\n1,2\n");
  EXPECT_EQ(error_of(fields, {"x", "y", "z"}),
            fields + ":2: expected 3 comma-separated fields (x,y,z), got 2");
  const std::string few = write("few.csv", "x,y,z\n1,2,3\n");
  EXPECT_EQ(error_of(few, {"x", "y", "z"}, 7), few + ": expected at least 7 data rows, got 1");
  const std::string empty = write("e.csv", "");
  EXPECT_EQ(error_of(empty, {"x"}), empty + ": empty file, expected the header 'x'");
  EXPECT_EQ(error_of("/nonexistent/p.csv", {"x"}), "/nonexistent/p.csv: cannot open file");
}

TEST(Csv, StrictlyIncreasingNamesTheLine) {
  const std::string path = write("t.csv", "t,x\n0,1\n0.1,1\n0.1,2\n");
  const CsvTable t = read_csv(path, {"t", "x"});
  try {
    t.require_strictly_increasing("t");
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()),
              path +
                  ":4: column 't' must increase strictly (timestamps sorted, no repeats), got "
                  "0.1 after 0.1");
  }
}

TEST(Csv, RowsRoundTripExactly) {
  const double third = 1.0 / 3.0;
  EXPECT_EQ(csv_row({third, -2.5}), "0.33333333333333331,-2.5");
}

TEST(AtomicFile, WritesAndReplacesWithoutTemporaryLeftovers) {
  const std::filesystem::path dir = test::temp_dir();
  const auto path = dir / "sub" / "out.txt";
  write_file_atomic(path, "first");
  write_file_atomic(path, "second");
  EXPECT_EQ(test::read_text(path), "second");
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir / "sub")) ++entries;
  EXPECT_EQ(entries, 1);
  EXPECT_THROW(write_file_atomic("/proc/definitely/not/here.txt", "x"), Error);
}

TEST(Csv, RecordsKeepTextAndTypeEachCellOnRequest) {
  const std::string path = write("mixed.csv",
                                 "name,n,seed,x\nspeed+pull,4,18446744073709551615,0.25\n"
                                 "base,-2,0,1e-3\n");
  const CsvRecords t = read_csv_records(path, {"name", "n", "seed", "x"});
  ASSERT_EQ(t.rows.size(), 2U);
  EXPECT_EQ(t.text(0, 0), "speed+pull");
  EXPECT_EQ(t.integer(1, 1), -2);
  EXPECT_EQ(t.unsigned_integer(0, 2), 18446744073709551615ULL);
  EXPECT_DOUBLE_EQ(t.number(1, 3), 1e-3);
  const auto error = [&](auto read) {
    try {
      read();
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(error([&] { (void)t.integer(0, 0); }),
            path + ":2: column 'name': expected an integer, got 'speed+pull'");
  EXPECT_EQ(error([&] { (void)t.unsigned_integer(1, 1); }),
            path + ":3: column 'n': expected a non-negative integer, got '-2'");
  EXPECT_EQ(error([&] { (void)t.integer(0, 3); }),
            path + ":2: column 'x': expected an integer, got '0.25'");
  const std::string short_row = write("short.csv", "a,b\nx\n");
  EXPECT_EQ(error([&] {
              (void)read_csv_records(short_row, {"a", "b"});
            }),
            short_row + ":2: expected 2 comma-separated fields (a,b), got 1");
}

}  // namespace
}  // namespace tandem
