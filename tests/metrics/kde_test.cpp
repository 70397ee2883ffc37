#include "tandem/metrics/kde.hpp"

#include <gtest/gtest.h>

#include <numbers>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

TEST(Kde, HandWorkedTwoPoints) {
  // samples 0 and 2: sd = sqrt(2), factor = 2^(-1/5); density at 1 is one kernel value
  const std::vector<double> s = {0.0, 2.0};
  const GaussianKde kde(s);
  const double h = std::sqrt(2.0) * std::pow(2.0, -0.2);
  EXPECT_DOUBLE_EQ(kde.kernel_stddev(), h);
  const double expected = std::exp(-0.5 / (h * h)) / (std::sqrt(2.0 * std::numbers::pi) * h);
  EXPECT_NEAR(kde(1.0), expected, 1e-15);
}

TEST(Kde, MatchesScipyGaussianKde) {
  Rng rng(5);
  std::vector<double> samples;
  for (int i = 0; i < 300; ++i)
    samples.push_back(i % 3 == 0 ? 4.0 + rng.normal() : std::exp(rng.normal()));
  std::vector<double> points;
  for (int i = 0; i <= 60; ++i) points.push_back(-1.0 + 0.15 * i);
  const nlohmann::json answer =
      test::run_oracle({{"op", "kde"}, {"samples", samples}, {"points", points}});
  const GaussianKde kde(samples);
  EXPECT_NEAR(kde.factor(), answer["factor"].get<double>(), 1e-15);
  const std::vector<double> density = kde.evaluate(points);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double expected = answer["density"][i].get<double>();
    EXPECT_NEAR(density[i], expected, 1e-12 + 1e-9 * expected) << points[i];
  }
}

TEST(Kde, RejectsDegenerateSamples) {
  EXPECT_THROW(GaussianKde(std::vector<double>{1.0}), DataError);
  EXPECT_THROW(GaussianKde(std::vector<double>{1.0, 1.0, 1.0}), DataError);
  EXPECT_THROW(GaussianKde(std::vector<double>{1.0, std::nan("")}), DataError);
}

}  // namespace
}  // namespace tandem
