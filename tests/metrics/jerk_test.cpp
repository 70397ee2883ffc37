#include "tandem/metrics/jerk.hpp"

#include <gtest/gtest.h>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

TEST(Gradient, HandWorkedUnevenSpacing) {
  // f = t^2 at t = 0, 1, 3: interior second-order formula is exact for quadratics
  Eigen::MatrixXd f(3, 1);
  f << 0.0, 1.0, 9.0;
  const Eigen::VectorXd t = (Eigen::VectorXd(3) << 0.0, 1.0, 3.0).finished();
  const Eigen::MatrixXd g = gradient(f, t);
  EXPECT_DOUBLE_EQ(g(0, 0), 1.0);    // first order edge: (1 - 0) / 1
  EXPECT_NEAR(g(1, 0), 2.0, 1e-15);  // exact derivative 2t at t = 1
  EXPECT_DOUBLE_EQ(g(2, 0), 4.0);    // (9 - 1) / 2
}

TEST(Jerk, StraightLineAtConstantSpeedHasNoJerk) {
  Eigen::VectorXd t(12);
  Eigen::MatrixXd x(12, 3);
  double time = 0.0;
  for (int i = 0; i < 12; ++i) {
    time += 0.05 + 0.01 * (i % 3);
    t[i] = time;
    x.row(i) << 0.5 * time, -0.2 * time, 0.1;
  }
  const JerkSeries j = jerk(x, t);
  ASSERT_EQ(j.magnitude.size(), 6);
  EXPECT_LT(j.magnitude.maxCoeff(), 1e-9);
  EXPECT_DOUBLE_EQ(j.timestamps[0], t[3]);
}

TEST(Jerk, MatchesNumpyGradientThreeTimesOnUnevenTimestamps) {
  Rng rng(11);
  const int n = 200;
  Eigen::VectorXd t(n);
  Eigen::MatrixXd x(n, 3);
  double time = 0.0;
  for (int i = 0; i < n; ++i) {
    time += 0.04 + 0.03 * rng.uniform();  // 14-25 Hz, jittery like a real control loop
    t[i] = time;
    x.row(i) << std::sin(2.0 * time) + 0.001 * rng.normal(), std::cos(time), 0.3 * time * time;
  }
  const nlohmann::json answer =
      test::run_oracle({{"op", "jerk"},
                        {"t", std::vector<double>(t.data(), t.data() + n)},
                        {"x", test::to_json_rows(x)}});
  const JerkSeries j = jerk(x, t);
  ASSERT_EQ(static_cast<std::size_t>(j.magnitude.size()), answer["jerk"].size());
  for (Eigen::Index i = 0; i < j.magnitude.size(); ++i) {
    const double expected = answer["jerk"][static_cast<std::size_t>(i)].get<double>();
    EXPECT_NEAR(j.magnitude[i], expected, 1e-9 * std::abs(expected)) << i;
  }
}

TEST(Jerk, MatchesNumpyOnUniformTimestamps) {
  const int n = 50;
  Eigen::VectorXd t(n);
  Eigen::MatrixXd x(n, 3);
  for (int i = 0; i < n; ++i) {
    t[i] = 0.125 * i;  // exactly uniform: numpy's central-difference branch
    x.row(i) << std::sin(t[i]), t[i] * t[i] * t[i], 0.2;
  }
  const nlohmann::json answer =
      test::run_oracle({{"op", "jerk"},
                        {"t", std::vector<double>(t.data(), t.data() + n)},
                        {"x", test::to_json_rows(x)}});
  const JerkSeries j = jerk(x, t);
  for (Eigen::Index i = 0; i < j.magnitude.size(); ++i) {
    const double expected = answer["jerk"][static_cast<std::size_t>(i)].get<double>();
    EXPECT_NEAR(j.magnitude[i], expected, 1e-12 * std::abs(expected)) << i;
  }
}

TEST(Jerk, RejectsUnsortedTimestamps) {
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(8, 0.0, 0.7);
  t[4] = t[3];
  EXPECT_THROW((void)jerk(Eigen::MatrixXd::Zero(8, 3), t), DataError);
  EXPECT_THROW((void)gradient(Eigen::MatrixXd::Zero(8, 1), t.reverse()), DataError);
}

TEST(Jerk, RejectsTooFewSamples) {
  EXPECT_THROW((void)jerk(Eigen::MatrixXd::Zero(6, 3), Eigen::VectorXd::LinSpaced(6, 0, 1)),
               DataError);
  EXPECT_THROW((void)jerk(Eigen::MatrixXd::Zero(8, 2), Eigen::VectorXd::LinSpaced(8, 0, 1)),
               DataError);
}

}  // namespace
}  // namespace tandem
