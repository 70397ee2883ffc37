#include "tandem/core/statistics.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {
void require_values(std::span<const double> values, const char* what) {
  if (values.empty()) throw DataError(fmt::format("{}: expected at least one value", what));
}
// the continued fraction of the regularised incomplete beta function (modified Lentz)
double beta_fraction(double a, double b, double x) {
  constexpr double kTiny = 1e-300;
  double c = 1.0;
  double d = 1.0 - (a + b) * x / (a + 1.0);
  d = 1.0 / (std::abs(d) < kTiny ? kTiny : d);
  double h = d;
  for (int m = 1; m <= 1000; ++m) {
    const double m2 = 2.0 * m;
    for (const double coefficient : {m * (b - m) * x / ((a + m2 - 1.0) * (a + m2)),
                                     -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1.0))}) {
      d = 1.0 + coefficient * d;
      d = 1.0 / (std::abs(d) < kTiny ? kTiny : d);
      c = 1.0 + coefficient / c;
      if (std::abs(c) < kTiny) c = kTiny;
      h *= d * c;
    }
    if (std::abs(d * c - 1.0) < 1e-16) break;
  }
  return h;
}

// I_x(a, b)
double regularized_beta(double a, double b, double x) {
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 1.0;
  const double log_front =
      std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  // the fraction converges fast below the mean; use the symmetry above it
  if (x < (a + 1.0) / (a + b + 2.0)) return std::exp(log_front) * beta_fraction(a, b, x) / a;
  return 1.0 - std::exp(log_front) * beta_fraction(b, a, 1.0 - x) / b;
}

}  // namespace

double student_t_two_sided_p(double t, double df) {
  if (std::isnan(t) || !(df > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  if (std::isinf(t)) return 0.0;
  return regularized_beta(df / 2.0, 0.5, df / (df + t * t));
}

ProportionInterval wilson_interval(int successes, int trials) {
  if (trials < 1 || successes < 0 || successes > trials) {
    throw DataError(
        fmt::format("wilson_interval: expected 0 <= successes <= trials, trials >= 1; "
                    "got {} of {}",
                    successes, trials));
  }
  constexpr double z = 1.959963984540054;  // the normal's 97.5 % quantile
  const double n = trials;
  const double p = successes / n;
  const double denominator = 1.0 + z * z / n;
  const double centre = (p + z * z / (2.0 * n)) / denominator;
  const double half = z / denominator * std::sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n));
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

double mcnemar_exact_p(int b, int c) {
  if (b < 0 || c < 0)
    throw DataError(fmt::format("mcnemar_exact_p: counts must be >= 0, got {} and {}", b, c));
  const int n = b + c;
  if (n == 0) return 1.0;
  // P(X <= min(b, c)) for X ~ Binomial(n, 1/2), summed in log space
  const double log_half_n = n * std::log(0.5);
  double tail = 0.0;
  for (int i = 0; i <= std::min(b, c); ++i) {
    tail += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) +
                     log_half_n);
  }
  return std::min(1.0, 2.0 * tail);
}

PairedTTest paired_t_test(std::span<const double> a, std::span<const double> b) {
  if (a.size() != b.size()) {
    throw DataError(
        fmt::format("paired t-test: the samples have {} and {} values; pairs need "
                    "equal lengths",
                    a.size(), b.size()));
  }
  if (a.size() < 2)
    throw DataError(fmt::format("paired t-test: expected at least 2 pairs, got {}", a.size()));
  std::vector<double> d(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) d[i] = a[i] - b[i];
  PairedTTest r;
  r.df = static_cast<int>(d.size()) - 1;
  const double m = mean(d);
  const double se = standard_deviation(d, 1) / std::sqrt(static_cast<double>(d.size()));
  r.t = m / se;  // 0 / 0 = NaN and m / 0 = +-Inf, as numpy's division gives scipy
  r.p = student_t_two_sided_p(r.t, r.df);
  return r;
}

double mean(std::span<const double> values) {
  require_values(values, "mean");
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum / static_cast<double>(values.size());
}

double standard_deviation(std::span<const double> values, int ddof) {
  if (static_cast<int>(values.size()) <= ddof) {
    throw DataError(fmt::format("standard_deviation: expected more than {} values, got {}", ddof,
                                values.size()));
  }
  const double m = mean(values);
  double ss = 0.0;
  for (double v : values) ss += (v - m) * (v - m);
  return std::sqrt(ss / static_cast<double>(static_cast<int>(values.size()) - ddof));
}

double percentile(std::span<const double> values, double q) {
  require_values(values, "percentile");
  if (!(q >= 0.0 && q <= 100.0)) {
    throw ConfigError(fmt::format("percentile: q must be in [0, 100], got {}", q));
  }
  std::vector<double> sorted(values.begin(), values.end());
  std::sort(sorted.begin(), sorted.end());
  // numpy's "linear" method: virtual index (n - 1) q / 100, interpolated between neighbours
  const double index = static_cast<double>(sorted.size() - 1) * q / 100.0;
  const auto below = static_cast<std::size_t>(std::floor(index));
  const std::size_t above = std::min(below + 1, sorted.size() - 1);
  const double fraction = index - static_cast<double>(below);
  return sorted[below] + (sorted[above] - sorted[below]) * fraction;
}

double median(std::span<const double> values) { return percentile(values, 50.0); }

namespace {

void require_valid(std::span<const SurvivalTime> samples) {
  for (const SurvivalTime& s : samples) {
    if (!std::isfinite(s.time) || s.time < 0.0)
      throw DataError(fmt::format("survival time must be finite and >= 0, got {}", s.time));
  }
}

// distinct event times of both samples, increasing
std::vector<double> event_times(std::span<const SurvivalTime> a, std::span<const SurvivalTime> b) {
  std::vector<double> t;
  for (auto samples : {a, b}) {
    for (const SurvivalTime& s : samples) {
      if (s.event) t.push_back(s.time);
    }
  }
  std::sort(t.begin(), t.end());
  t.erase(std::unique(t.begin(), t.end()), t.end());
  return t;
}

// at risk at t (time >= t) and events at t
std::pair<double, double> risk_and_events(std::span<const SurvivalTime> samples, double t) {
  double at_risk = 0.0, events = 0.0;
  for (const SurvivalTime& s : samples) {
    if (s.time >= t) ++at_risk;
    if (s.event && s.time == t) ++events;
  }
  return {at_risk, events};
}

}  // namespace

double KaplanMeier::median() const {
  for (std::size_t i = 0; i < times.size(); ++i) {
    if (survival[i] <= 0.5) return times[i];
  }
  return std::numeric_limits<double>::quiet_NaN();
}

KaplanMeier kaplan_meier(std::span<const SurvivalTime> samples) {
  require_valid(samples);
  KaplanMeier km;
  double s = 1.0;
  for (double t : event_times(samples, {})) {
    const auto [at_risk, events] = risk_and_events(samples, t);
    s *= 1.0 - events / at_risk;
    km.times.push_back(t);
    km.survival.push_back(s);
  }
  return km;
}

LogRankTest log_rank_test(std::span<const SurvivalTime> a, std::span<const SurvivalTime> b) {
  require_valid(a);
  require_valid(b);
  double observed_minus_expected = 0.0, variance = 0.0;
  for (double t : event_times(a, b)) {
    const auto [n_a, d_a] = risk_and_events(a, t);
    const auto [n_b, d_b] = risk_and_events(b, t);
    const double n = n_a + n_b, d = d_a + d_b;
    observed_minus_expected += d_a - d * n_a / n;
    if (n > 1.0) variance += d * (n_a / n) * (n_b / n) * (n - d) / (n - 1.0);
  }
  LogRankTest out;
  if (variance <= 0.0) return out;
  out.chi2 = observed_minus_expected * observed_minus_expected / variance;
  out.p = std::erfc(std::sqrt(out.chi2 / 2.0));  // chi-square, 1 df
  return out;
}

}  // namespace tandem
