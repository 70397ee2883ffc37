#include "tandem/core/statistics.hpp"

#include <gtest/gtest.h>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

TEST(Statistics, HandWorkedValues) {
  const std::vector<double> v = {4.0, 1.0, 3.0, 2.0};
  EXPECT_DOUBLE_EQ(mean(v), 2.5);
  EXPECT_DOUBLE_EQ(median(v), 2.5);
  EXPECT_DOUBLE_EQ(percentile(v, 90.0), 3.7);  // index 2.7 between 3 and 4
  EXPECT_DOUBLE_EQ(percentile(v, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(percentile(v, 100.0), 4.0);
  EXPECT_DOUBLE_EQ(standard_deviation(v, 1), std::sqrt(5.0 / 3.0));
  EXPECT_THROW((void)mean(std::vector<double>{}), DataError);
  EXPECT_THROW((void)percentile(v, 101.0), ConfigError);
}

TEST(Statistics, MatchesNumpy) {
  Rng rng(7);
  std::vector<double> v;
  for (int i = 0; i < 257; ++i) v.push_back(std::exp(rng.normal()));
  const std::vector<double> q = {0.0, 10.0, 33.3, 50.0, 90.0, 99.0, 100.0};
  const nlohmann::json answer = test::run_oracle({{"op", "statistics"}, {"values", v}, {"q", q}});
  for (std::size_t i = 0; i < q.size(); ++i) {
    EXPECT_NEAR(percentile(v, q[i]), answer["percentiles"][i].get<double>(), 1e-12) << q[i];
  }
  EXPECT_NEAR(median(v), answer["median"].get<double>(), 1e-12);
  EXPECT_NEAR(mean(v), answer["mean"].get<double>(), 1e-12);
  EXPECT_NEAR(standard_deviation(v, 1), answer["std1"].get<double>(), 1e-12);
}

TEST(Rng, SameSeedSameNumbersAndSaneMoments) {
  Rng a(42);
  Rng b(42);
  double sum = 0.0;
  double sum_sq = 0.0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = a.normal();
    ASSERT_EQ(x, b.normal());
    sum += x;
    sum_sq += x * x;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.01);  // 4.5 standard errors
  EXPECT_NEAR(sum_sq / n, 1.0, 0.015);
  Rng c(1);
  int counts[3] = {0, 0, 0};
  for (int i = 0; i < 30000; ++i) ++counts[c.below(3)];
  for (int k : counts) EXPECT_NEAR(k, 10000, 400);
  EXPECT_THROW((void)c.below(0), ConfigError);
}

}  // namespace
}  // namespace tandem
