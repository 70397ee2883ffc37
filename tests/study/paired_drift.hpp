#pragma once
// The closed-loop check that steering holds a trained policy still, on paired idle trials.

#include <gtest/gtest.h>

#include <vector>

#include "tandem/core/statistics.hpp"

namespace tandem::test {

/// Splits `rows` (each with drift_m) into base rows (`is_base`) and steered ones, trial by trial
/// in order, and expects each steered trial to drift less than its paired base trial and the
/// steered mean below half the base mean.
template <class Row, class IsBase>
void expect_paired_drift_halved(const std::vector<Row>& rows, IsBase is_base, std::size_t trials) {
  std::vector<double> base, steered;
  for (const Row& r : rows) (is_base(r) ? base : steered).push_back(r.drift_m);
  ASSERT_EQ(base.size(), trials);
  ASSERT_EQ(steered.size(), trials);
  for (std::size_t k = 0; k < trials; ++k) EXPECT_LT(steered[k], base[k]) << "trial " << k;
  EXPECT_LT(mean(steered), 0.5 * mean(base)) << mean(steered) << " m vs " << mean(base) << " m";
}

}  // namespace tandem::test
