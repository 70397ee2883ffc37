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

TEST(Statistics, WilsonIntervalsAndMcNemarMatchScipyBinomtest) {
  const std::vector<std::pair<int, int>> proportions = {{0, 10}, {8, 10},  {10, 10}, {7, 20},
                                                        {1, 1},  {13, 40}, {0, 1}};
  const std::vector<std::pair<int, int>> discordant = {{0, 0}, {1, 0},  {5, 0}, {3, 3},
                                                       {2, 9}, {12, 4}, {0, 30}};
  nlohmann::json p = nlohmann::json::array(), d = nlohmann::json::array();
  for (const auto& [k, n] : proportions) p.push_back({k, n});
  for (const auto& [b, c] : discordant) d.push_back({b, c});
  const nlohmann::json answer =
      test::run_oracle({{"op", "binomial"}, {"proportions", p}, {"discordant", d}});
  for (std::size_t i = 0; i < proportions.size(); ++i) {
    const ProportionInterval ci = wilson_interval(proportions[i].first, proportions[i].second);
    EXPECT_NEAR(ci.low, answer["wilson"][i][0].get<double>(), 1e-9) << i;
    EXPECT_NEAR(ci.high, answer["wilson"][i][1].get<double>(), 1e-9) << i;
  }
  for (std::size_t i = 0; i < discordant.size(); ++i) {
    EXPECT_NEAR(mcnemar_exact_p(discordant[i].first, discordant[i].second),
                answer["mcnemar"][i].get<double>(), 1e-12)
        << i;
  }
  EXPECT_NEAR(mcnemar_exact_p(5, 0), 0.0625, 1e-12);  // hand-worked: 2 / 2^5
  EXPECT_THROW((void)wilson_interval(3, 2), DataError);
  EXPECT_THROW((void)wilson_interval(0, 0), DataError);
  EXPECT_THROW((void)mcnemar_exact_p(-1, 2), DataError);
}

TEST(Statistics, PairedTTestMatchesScipyTtestRel) {
  // hand-worked: differences 1, 2, 3 -> mean 2, sd 1, t = 2 / (1 / sqrt 3) = 2 sqrt 3, df 2
  const std::vector<double> x = {2, 4, 6}, y = {1, 2, 3};
  const PairedTTest h = paired_t_test(x, y);
  EXPECT_DOUBLE_EQ(h.t, 2.0 * std::sqrt(3.0));
  EXPECT_EQ(h.df, 2);
  // for df = 2 the two-sided p has a closed form: 1 - t / sqrt(2 + t^2)
  EXPECT_NEAR(h.p, 1.0 - h.t / std::sqrt(2.0 + h.t * h.t), 1e-14);

  // fixed data (a simulated user study's times on task) and seeded draws of several sizes
  nlohmann::json pairs = nlohmann::json::array();
  pairs.push_back({{412.0, 388.5, 455.2, 401.1, 398.7, 430.0, 377.3, 420.9},
                   {398.2, 380.1, 431.0, 405.3, 371.2, 419.4, 372.8, 400.6}});
  Rng rng(11);
  for (int n : {2, 3, 5, 16, 40, 200}) {
    std::vector<double> a, b;
    for (int i = 0; i < n; ++i) {
      a.push_back(rng.normal());
      b.push_back(a.back() + 0.3 + 0.5 * rng.normal());
    }
    pairs.push_back({a, b});
  }
  pairs.push_back({{1.0, 2.0, 3.0}, {1.0, 2.0, 3.0 - 1e-9}});  // tiny differences, p near 0.42
  const nlohmann::json answer = test::run_oracle({{"op", "ttest_rel"}, {"pairs", pairs}});
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const auto a = pairs[i][0].get<std::vector<double>>();
    const auto b = pairs[i][1].get<std::vector<double>>();
    const PairedTTest r = paired_t_test(a, b);
    const nlohmann::json& s = answer["results"][i];
    EXPECT_NEAR(r.t, s["t"].get<double>(), 1e-9 * std::max(1.0, std::abs(r.t))) << i;
    EXPECT_EQ(r.df, s["df"].get<int>()) << i;
    EXPECT_NEAR(r.p, s["p"].get<double>(), 1e-12) << i;
  }
  // every difference equal: t is infinite and p 0; every difference 0: both NaN (scipy's)
  const std::vector<double> shifted = {2, 3, 4};
  EXPECT_TRUE(std::isinf(paired_t_test(shifted, y).t));
  EXPECT_EQ(paired_t_test(shifted, y).p, 0.0);
  EXPECT_TRUE(std::isnan(paired_t_test(y, y).p));
  EXPECT_THROW((void)paired_t_test(x, std::vector<double>{1, 2}), DataError);
  EXPECT_THROW((void)paired_t_test(std::vector<double>{1}, std::vector<double>{2}), DataError);
}

TEST(Survival, KaplanMeierAndLogRankByHand) {
  // events at 1, 2 and 4, one censored at 3: S = 3/4, 3/4 * 2/3 = 1/2, 0; the median is 2
  const std::vector<SurvivalTime> a{{1, true}, {2, true}, {3, false}, {4, true}};
  const KaplanMeier km = kaplan_meier(a);
  ASSERT_EQ(km.times, (std::vector<double>{1, 2, 4}));
  EXPECT_NEAR(km.survival[0], 0.75, 1e-15);
  EXPECT_NEAR(km.survival[1], 0.5, 1e-15);
  EXPECT_EQ(km.survival[2], 0.0);
  EXPECT_EQ(km.median(), 2.0);
  // every session censored: no median, and a log-rank test without events says nothing
  const std::vector<SurvivalTime> capped{{360, false}, {360, false}};
  EXPECT_TRUE(std::isnan(kaplan_meier(capped).median()));
  EXPECT_EQ(log_rank_test(capped, capped).p, 1.0);
  // one event each at 1 (a) and 2 (b), two at risk each: O - E = 1 - 1/2 at t = 1 and
  // 0 - 1/3 at t = 2, V = 1/4 + 2/9
  const std::vector<SurvivalTime> x{{1, true}, {3, false}}, y{{2, true}, {3, false}};
  const double chi2 = (0.5 - 1.0 / 3) * (0.5 - 1.0 / 3) / (0.25 + 2.0 / 9);
  EXPECT_NEAR(log_rank_test(x, y).chi2, chi2, 1e-12);
  EXPECT_THROW((void)kaplan_meier(std::vector<SurvivalTime>{{-1, true}}), DataError);
}

TEST(Survival, LogRankMatchesANumpyPortAndScipysChiSquare) {
  Rng rng(17);
  for (int round = 0; round < 4; ++round) {
    std::vector<SurvivalTime> a, b;
    nlohmann::json ja = nlohmann::json::array(), jb = nlohmann::json::array();
    for (int i = 0; i < 12; ++i) {
      // times rounded to 10 s so that ties happen; censored at 360 s like the user study
      const double ta = std::min(360.0, 10.0 * std::round(20.0 + 8.0 * std::abs(rng.normal())));
      const double tb = std::min(360.0, 10.0 * std::round(26.0 + 8.0 * std::abs(rng.normal())));
      a.push_back({ta, ta < 360.0});
      b.push_back({tb, tb < 360.0});
      ja.push_back({ta, ta < 360.0});
      jb.push_back({tb, tb < 360.0});
    }
    const nlohmann::json ref = test::run_oracle({{"op", "survival"}, {"a", ja}, {"b", jb}});
    const LogRankTest t = log_rank_test(a, b);
    EXPECT_NEAR(t.chi2, ref["chi2"].get<double>(), 1e-10);
    EXPECT_NEAR(t.p, ref["p"].get<double>(), 1e-10);
    const KaplanMeier km = kaplan_meier(a);
    EXPECT_EQ(km.times, ref["times"].get<std::vector<double>>());
    const std::vector<double> s = ref["survival"];
    for (std::size_t i = 0; i < s.size(); ++i) EXPECT_NEAR(km.survival[i], s[i], 1e-12);
  }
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

TEST(Rng, AChanceOfZeroDrawsNothingAndOthersHitAtTheirRate) {
  Rng a(7);
  Rng b(7);
  for (int i = 0; i < 100; ++i) {
    ASSERT_FALSE(a.chance(0.0));
    ASSERT_FALSE(a.chance(-0.5));
  }
  EXPECT_EQ(a.uniform(), b.uniform());  // the sequence did not move
  int hits = 0;
  for (int i = 0; i < 40000; ++i) hits += a.chance(0.25) ? 1 : 0;
  EXPECT_NEAR(hits, 10000, 350);  // 4 standard errors (sqrt(40000 * 0.25 * 0.75) = 87)
  Rng c(3);
  Rng d(3);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(c.chance(0.6), d.uniform() < 0.6);  // one draw each
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(c.chance(1.0));
}

}  // namespace
}  // namespace tandem
