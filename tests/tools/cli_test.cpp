// The tandem binary end to end: outputs and every bad-input message.

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "../steering/clustered_points.hpp"
#include "oracle.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/steering/basins.hpp"

namespace tandem {
namespace {

class Cli : public ::testing::Test {
 protected:
  std::string dir_ = test::temp_dir();
  std::string write(const std::string& name, const std::string& content) {
    const std::string path = dir_ + "/" + name;
    std::ofstream(path) << content;
    return path;
  }
  std::string trajectory(int rows) {
    std::string csv = "t,x,y,z\n";
    for (int i = 0; i < rows; ++i) {
      const double t = 0.05 * i + 0.01 * (i % 2);
      csv += csv_row({t, std::sin(t), 0.1 * t * t, 0.3}) + "\n";
    }
    return write("trajectory.csv", csv);
  }
};

TEST_F(Cli, BasinsWritesSortedJson) {
  const PointSet points = test::clustered_points(5);
  std::string csv = "x,y,z\n";
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    csv += csv_row({points(i, 0), points(i, 1), points(i, 2)}) + "\n";
  }
  const std::string in = write("points.csv", csv);
  const std::string out = dir_ + "/basins.json";
  const test::CliResult r =
      test::run_cli("basins --points " + in + " --out " + out + " --min-support 5");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream f(out);
  const nlohmann::json json = nlohmann::json::parse(f);
  ASSERT_TRUE(json.contains("bandwidth"));
  ASSERT_GE(json["basins"].size(), 4u);
  for (std::size_t j = 1; j < json["basins"].size(); ++j) {
    EXPECT_GE(json["basins"][j - 1]["support"].get<int>(), json["basins"][j]["support"].get<int>());
  }
  BasinConfig config;
  config.min_support = 5;
  config.min_radius = 0.03;  // the CLI's default floor
  EXPECT_EQ(json, Basins::fit(points, config).to_json());
}

TEST_F(Cli, JerkPrintsSummaryAndWritesInteriorSamples) {
  const std::string in = trajectory(40);
  const std::string out = dir_ + "/jerk.csv";
  const test::CliResult r = test::run_cli("jerk --trajectory " + in + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json summary = nlohmann::json::parse(r.output);
  EXPECT_EQ(summary["n"].get<int>(), 34);
  const CsvTable table = read_csv(out, {"t", "jerk"}, 34);
  EXPECT_EQ(table.values.rows(), 34);
  std::vector<double> v(table.values.col(1).data(), table.values.col(1).data() + 34);
  std::sort(v.begin(), v.end());
  EXPECT_NEAR(summary["median"].get<double>(), 0.5 * (v[16] + v[17]), 1e-12);
  EXPECT_GE(summary["p90"].get<double>(), summary["median"].get<double>());
}

TEST_F(Cli, DriftPrintsPathLength) {
  const std::string in = write("square.csv", "t,x,y,z\n0,0,0,0\n1,0.03,0.04,0\n2,0.03,0.04,0.01\n");
  const test::CliResult r = test::run_cli("drift --trajectory " + in);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NEAR(std::stod(r.output), 0.06, 1e-9);
}

TEST_F(Cli, DemoWritesTheReportWithItsPlot) {
  const test::CliResult r = test::run_cli("demo --calls 60 --episodes 6 --out " + dir_ + "/demo");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string text = test::read_text(dir_ + "/demo/report.md");
  EXPECT_NE(text.find("| steer + pull, in basin | 60 |"), std::string::npos) << text;
  EXPECT_NE(text.find("(end_distance.svg)"), std::string::npos);
  const std::string plot = test::read_text(dir_ + "/demo/end_distance.svg");
  EXPECT_EQ(plot.rfind("<svg", 0), 0u);
  EXPECT_NE(plot.find("</svg>"), std::string::npos);
  // two conditions x 20 bins, plus the background and two legend swatches
  std::size_t rects = 0;
  for (std::size_t at = plot.find("<rect"); at != std::string::npos;
       at = plot.find("<rect", at + 1))
    ++rects;
  EXPECT_EQ(rects, 43u);
  EXPECT_NO_THROW((void)Basins::load(dir_ + "/demo/basins.json"));
}

TEST_F(Cli, BadInputNamesFileLineAndExpectation) {
  struct Case {
    std::string args;
    std::string file_content;
    std::string message;  // after "tandem: error: PATH"
  };
  const std::vector<Case> cases = {
      {"jerk --trajectory", "x,y,z\n1,2,3\n", ":1: expected the header 't,x,y,z', got 'x,y,z'"},
      {"jerk --trajectory", "t,x,y,z\n0,1,2,3\n0.1,1,oops,3\n",
       ":3: column 'y': expected a number, got 'oops'"},
      {"drift --trajectory", "t,x,y,z\n0,1,2,3\n0.1,1,NaN,3\n",
       ":3: column 'y': expected a finite number, got 'NaN'"},
      {"jerk --trajectory", "t,x,y,z\n0,0,0,0\n0.1,0,0,0\n",
       ": expected at least 7 data rows, got 2"},
      {"drift --trajectory", "t,x,y,z\n0,0,0,0\n0.2,0,0,0\n0.1,0,0,0\n",
       ":4: column 't' must increase strictly (timestamps sorted, no repeats), got 0.1 after 0.2"},
      {"basins --out /dev/null --points", "x,y\n1,2\n",
       ":1: expected the header 'x,y,z', got 'x,y'"},
      {"basins --out /dev/null --points", "x,y,z\n", ": expected at least 1 data rows, got 0"},
      {"jerk --trajectory",
       "t,x,y,z\n0,0,0,0\n1e-120,1,0,0\n2e-120,8,0,0\n3e-120,27,0,0\n4e-120,64,0,0\n"
       "5e-120,125,0,0\n6e-120,216,0,0\n",
       ": jerk: the positions or their third derivative are not finite (NaN positions, or "
       "timestamps too close together for the positions' scale)"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string path = write("bad" + std::to_string(i) + ".csv", cases[i].file_content);
    const test::CliResult r = test::run_cli(cases[i].args + " " + path);
    EXPECT_NE(r.exit_code, 0) << cases[i].args;
    EXPECT_EQ(r.output, "tandem: error: " + path + cases[i].message + "\n") << cases[i].args;
  }
  const test::CliResult missing = test::run_cli("drift --trajectory " + dir_ + "/none.csv");
  EXPECT_EQ(missing.output, "tandem: error: " + dir_ + "/none.csv: cannot open file\n");
  EXPECT_NE(test::run_cli("basins --points x.csv").exit_code, 0);  // --out is required
}

}  // namespace
}  // namespace tandem
