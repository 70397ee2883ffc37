#include "tandem/steering/basins.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "clustered_points.hpp"
#include "oracle.hpp"
#include "tandem/core/error.hpp"

namespace tandem {
namespace {

TEST(Basins, RadiusIsThe90thPercentileOfMemberDistancesAsNumpy) {
  const PointSet points = test::clustered_points(8);
  BasinConfig config;
  config.min_support = 1;
  const nlohmann::json answer = test::run_oracle(
      {{"op", "meanshift"}, {"points", test::to_json_rows(points)}, {"bin_seeding", false}});
  const Basins basins = Basins::fit(points, config);
  // sklearn orders by intensity, basins by support: match them by centre
  ASSERT_EQ(static_cast<std::size_t>(basins.size()), answer["centers"].size());
  for (std::size_t c = 0; c < answer["centers"].size(); ++c) {
    const Eigen::Vector3d centre(answer["centers"][c][0].get<double>(),
                                 answer["centers"][c][1].get<double>(),
                                 answer["centers"][c][2].get<double>());
    const Basin& b = basins.at(basins.nearest(centre));
    EXPECT_NEAR((b.center - centre).norm(), 0.0, 1e-9);
    EXPECT_NEAR(b.radius, answer["radius90"][c].get<double>(), 1e-12);
    EXPECT_EQ(b.support, answer["support"][c].get<int>());
  }
  for (int j = 1; j < basins.size(); ++j) EXPECT_GE(basins.at(j - 1).support, basins.at(j).support);
  EXPECT_NEAR(basins.bandwidth(), answer["estimated_bandwidth"].get<double>(), 1e-12);
}

TEST(Basins, SmallClustersAreDropped) {
  const PointSet points = test::clustered_points(8);
  BasinConfig config;
  config.min_support = 60;
  const Basins basins = Basins::fit(points, config);
  for (const Basin& b : basins.all()) EXPECT_GE(b.support, 60);
  config.min_support = 100000;
  EXPECT_THROW((void)Basins::fit(points, config), DataError);
}

TEST(Basins, JsonRoundTripIsExact) {
  const Basins basins(0.031, {{{0.1, 0.2, 1.0 / 3.0}, 0.02, 30}, {{0.4, -0.1, 0.3}, 0.015, 80}});
  EXPECT_EQ(basins.at(0).support, 80);  // sorted by support
  const std::string path = test::temp_dir() + "/basins.json";
  basins.save(path);
  const Basins loaded = Basins::load(path);
  ASSERT_EQ(loaded.size(), 2);
  EXPECT_EQ(loaded.bandwidth(), 0.031);
  EXPECT_EQ(loaded.at(1).center.z(), 1.0 / 3.0);
  EXPECT_EQ(loaded.at(1).radius, 0.02);
  EXPECT_EQ(loaded.to_json(), basins.to_json());
  EXPECT_EQ(basins.nearest({0.39, -0.1, 0.3}), 0);
  EXPECT_EQ(Basins().nearest({0, 0, 0}), -1);
}

std::string load_error(const std::string& text) {
  const std::string path = test::temp_dir() + "/b.json";
  std::ofstream(path) << text;
  try {
    (void)Basins::load(path);
  } catch (const DataError& e) {
    return std::string(e.what()).substr(path.size());
  }
  return "no error";
}

TEST(Basins, BadJsonNamesTheField) {
  EXPECT_EQ(load_error("[1]"), ": expected a JSON object with 'bandwidth' and 'basins'");
  EXPECT_EQ(load_error(R"({"basins": []})"), ": field 'bandwidth' must be a number");
  EXPECT_EQ(load_error(R"({"bandwidth": 0.1})"),
            ": field 'basins' must be a list of {center: [x, y, z], radius, support}");
  EXPECT_EQ(
      load_error(
          R"({"bandwidth": 0.1, "basins": [{"center": [1, 2], "radius": 0.1, "support": 3}]})"),
      ": basins[0]: field 'center' must be a list of 3 numbers [x, y, z]");
  EXPECT_EQ(
      load_error(
          R"({"bandwidth": 0.1, "basins": [{"center": [1, 2, 3], "radius": -1, "support": 3}]})"),
      ": basins[0]: field 'radius' must be >= 0");
  EXPECT_EQ(
      load_error(
          R"({"bandwidth": 0.1, "basins": [{"center": [1, 2, 3], "radius": 1, "support": 2.5}]})"),
      ": basins[0]: field 'support' must be a non-negative integer");
  EXPECT_NE(load_error("{oops").find("not valid JSON"), std::string::npos);
  EXPECT_EQ(
      load_error(
          R"({"bandwidth": 0.1, "basins": [{"center": [1, 2, 3], "radius": 1, "support": 3000000000}]})"),
      ": basins[0]: field 'support' must be a non-negative integer");
}

}  // namespace
}  // namespace tandem

namespace tandem {
namespace {

TEST(Basins, MinRadiusFloorsABasinOfIdenticalWaitingPoints) {
  PointSet points(30, 3);
  for (int i = 0; i < 30; ++i)
    points.row(i) = i < 20 ? Eigen::RowVector3d(0, -0.04, 0.2) : Eigen::RowVector3d(0.3, 0, 0.2);
  BasinConfig config;
  config.meanshift.bandwidth = 0.05;
  EXPECT_NEAR(Basins::fit(points, config).at(0).radius, 0.0, 1e-12);
  config.min_radius = 0.03;
  const Basins floored = Basins::fit(points, config);
  EXPECT_DOUBLE_EQ(floored.at(0).radius, 0.03);
  EXPECT_EQ(floored.at(0).support, 20);
  config.min_radius = -1;
  EXPECT_THROW((void)Basins::fit(points, config), ConfigError);
}

}  // namespace
}  // namespace tandem
