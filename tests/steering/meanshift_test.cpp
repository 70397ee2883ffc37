#include "tandem/steering/meanshift.hpp"

#include <gtest/gtest.h>

#include "clustered_points.hpp"
#include "oracle.hpp"
#include "tandem/core/error.hpp"

namespace tandem {
namespace {

void expect_same_as_sklearn(const PointSet& points, const MeanShiftConfig& config) {
  nlohmann::json request = {{"op", "meanshift"},
                            {"points", test::to_json_rows(points)},
                            {"bin_seeding", config.bin_seeding},
                            {"min_bin_freq", config.min_bin_freq},
                            {"quantile", config.quantile}};
  if (config.bandwidth > 0.0) request["bandwidth"] = config.bandwidth;
  const nlohmann::json answer = test::run_oracle(request);

  const double estimated = estimate_bandwidth(points, config.quantile);
  EXPECT_NEAR(estimated, answer["estimated_bandwidth"].get<double>(), 1e-9 * estimated);

  const MeanShiftResult result = mean_shift(points, config);
  const Eigen::MatrixXd expected_centres = test::matrix_from_json(answer["centers"]);
  ASSERT_EQ(result.centers.rows(), expected_centres.rows());
  for (Eigen::Index c = 0; c < expected_centres.rows(); ++c) {
    for (Eigen::Index d = 0; d < 3; ++d) {
      EXPECT_NEAR(result.centers(c, d), expected_centres(c, d), 1e-9) << "centre " << c;
    }
  }
  EXPECT_EQ(result.labels, answer["labels"].get<std::vector<int>>());
  EXPECT_EQ(result.n_iter, answer["n_iter"].get<int>());
}

TEST(MeanShift, MatchesSklearnWithEstimatedBandwidth) {
  const PointSet points = test::clustered_points(1);
  MeanShiftConfig config;
  expect_same_as_sklearn(points, config);
}

TEST(MeanShift, MatchesSklearnWithBinSeeding) {
  const PointSet points = test::clustered_points(2);
  MeanShiftConfig config;
  config.bin_seeding = true;
  expect_same_as_sklearn(points, config);
  config.min_bin_freq = 5;
  expect_same_as_sklearn(points, config);
}

TEST(MeanShift, MatchesSklearnWithGivenBandwidthAndQuantile) {
  const PointSet points = test::clustered_points(3);
  MeanShiftConfig config;
  config.bandwidth = 0.05;
  config.quantile = 0.1;
  expect_same_as_sklearn(points, config);
  config.bin_seeding = true;
  config.bandwidth = 0.035;
  expect_same_as_sklearn(points, config);
}

TEST(MeanShift, BinSeedsMatchSklearnIncludingFloat32Rounding) {
  const PointSet points = test::clustered_points(4);
  for (const double bin_size : {0.02, 0.0371}) {
    for (const int min_freq : {1, 3}) {
      const nlohmann::json answer = test::run_oracle({{"op", "bin_seeds"},
                                                      {"points", test::to_json_rows(points)},
                                                      {"bin_size", bin_size},
                                                      {"min_bin_freq", min_freq}});
      const Eigen::MatrixXd expected = test::matrix_from_json(answer["seeds"]);
      const PointSet seeds = bin_seeds(points, bin_size, min_freq);
      ASSERT_EQ(seeds.rows(), expected.rows());
      // the same bins in the same (first-seen) order, bit for bit
      for (Eigen::Index i = 0; i < seeds.rows(); ++i) {
        for (Eigen::Index d = 0; d < 3; ++d) ASSERT_EQ(seeds(i, d), expected(i, d)) << i;
      }
    }
  }
}

TEST(MeanShift, HandWorkedTwoClusters) {
  PointSet points(5, 3);
  points << 0, 0, 0,  //
      0.1, 0, 0,      //
      0, 0.1, 0,      //
      5, 5, 5,        //
      5.1, 5, 5;
  MeanShiftConfig config;
  config.bandwidth = 1.0;
  const MeanShiftResult r = mean_shift(points, config);
  ASSERT_EQ(r.centers.rows(), 2);
  EXPECT_NEAR(r.centers(0, 0), 0.1 / 3.0, 1e-15);  // 3 points beat 2
  EXPECT_NEAR(r.centers(1, 0), 5.05, 1e-15);
  EXPECT_EQ(r.labels, (std::vector<int>{0, 0, 0, 1, 1}));
  EXPECT_EQ(r.intensity, (std::vector<int>{3, 2}));
  // k = int(5 * 0.3) = 1: the point itself, so every distance is 0
  EXPECT_EQ(estimate_bandwidth(points, 0.3), 0.0);
  EXPECT_THROW((void)mean_shift(points, MeanShiftConfig{}), DataError);  // bandwidth 0
}

TEST(MeanShift, RejectsBadInput) {
  EXPECT_THROW((void)mean_shift(PointSet(0, 3), MeanShiftConfig{}), DataError);
  PointSet nan_points = PointSet::Zero(3, 3);
  nan_points(1, 1) = std::nan("");
  EXPECT_THROW((void)mean_shift(nan_points, MeanShiftConfig{}), DataError);
  MeanShiftConfig bad;
  bad.quantile = 0.0;
  EXPECT_THROW(bad.validate(), ConfigError);
}

}  // namespace
}  // namespace tandem
