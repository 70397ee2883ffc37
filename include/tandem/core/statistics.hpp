#pragma once
// Summary statistics with numpy's definitions.

#include <span>
#include <vector>

namespace tandem {

/// Arithmetic mean; throws DataError for an empty sample.
[[nodiscard]] double mean(std::span<const double> values);
/// Standard deviation with `ddof` delta degrees of freedom (numpy.std); throws DataError when
/// there are no more than ddof values.
[[nodiscard]] double standard_deviation(std::span<const double> values, int ddof = 1);
/// numpy.percentile(values, q) with the default linear interpolation, q in [0, 100]; throws
/// DataError for an empty sample and ConfigError for q out of range.
[[nodiscard]] double percentile(std::span<const double> values, double q);
/// numpy.median.
[[nodiscard]] double median(std::span<const double> values);

/// The result of a paired t-test.
struct PairedTTest {
  double t = 0.0;  ///< mean difference / its standard error (+-Inf when every difference is equal)
  int df = 0;      ///< pairs - 1
  double p = 1.0;  ///< two-sided p-value (NaN when every difference is 0, as scipy)
};

/// scipy.stats.ttest_rel(a, b): a two-sided t-test of the differences a_i - b_i. Throws
/// DataError when the samples differ in length or hold fewer than two pairs.
[[nodiscard]] PairedTTest paired_t_test(std::span<const double> a, std::span<const double> b);

/// P(|T| >= |t|) for Student's t with `df` degrees of freedom (the two-sided p-value).
[[nodiscard]] double student_t_two_sided_p(double t, double df);

/// A closed interval of a proportion.
struct ProportionInterval {
  double low = 0.0;
  double high = 1.0;
};

/// The 95 % Wilson score interval of `successes` in `trials`
/// (scipy.stats.binomtest(successes, trials).proportion_ci(method="wilson")). Throws DataError
/// for trials < 1 or successes outside [0, trials].
[[nodiscard]] ProportionInterval wilson_interval(int successes, int trials);

/// The exact McNemar test of paired binary outcomes: `b` pairs changed one way, `c` the other;
/// the two-sided p of min(b, c) under Binomial(b + c, 1/2) (scipy.stats.binomtest), 1 for none.
/// Throws DataError for a negative count.
[[nodiscard]] double mcnemar_exact_p(int b, int c);

/// One time-to-event observation: `event` false when it was censored at `time` (e.g. a session
/// stopped by the time limit before the task was done).
struct SurvivalTime {
  double time = 0.0;
  bool event = true;
};

/// The Kaplan-Meier estimate: S(t) just after each distinct event time, in increasing order.
struct KaplanMeier {
  std::vector<double> times;
  std::vector<double> survival;
  /// The first event time with S(t) <= 0.5; NaN when S stays above 0.5 (too much censoring).
  [[nodiscard]] double median() const;
};

/// The product-limit estimate over `samples`; throws DataError for a non-finite or negative time.
[[nodiscard]] KaplanMeier kaplan_meier(std::span<const SurvivalTime> samples);

/// The two-sample log-rank test: chi-square with 1 degree of freedom and its p-value
/// (p = 1 when no event happened at all).
struct LogRankTest {
  double chi2 = 0.0;
  double p = 1.0;
};

/// Log-rank test of `a` against `b`: at every distinct event time the observed minus expected
/// events of `a` given the numbers at risk, summed, over its hypergeometric variance.
[[nodiscard]] LogRankTest log_rank_test(std::span<const SurvivalTime> a,
                                        std::span<const SurvivalTime> b);

}  // namespace tandem
