#pragma once
// Generated waiting positions for the basin and MeanShift tests.

#include "tandem/core/random.hpp"
#include "tandem/steering/meanshift.hpp"

namespace tandem::test {

/// Four 3-D clusters of different sizes and spreads (1-3 cm) plus a few scattered points.
inline PointSet clustered_points(std::uint64_t seed) {
  Rng rng(seed);
  const double centres[4][3] = {
      {0.45, 0.20, 0.25}, {0.30, -0.15, 0.35}, {0.60, 0.0, 0.15}, {0.35, 0.25, 0.45}};
  const int sizes[4] = {220, 150, 90, 40};
  const double spreads[4] = {0.012, 0.02, 0.01, 0.03};
  const int scattered = 12;
  PointSet points(220 + 150 + 90 + 40 + scattered, 3);
  Eigen::Index row = 0;
  for (int c = 0; c < 4; ++c) {
    for (int i = 0; i < sizes[c]; ++i, ++row) {
      for (int d = 0; d < 3; ++d) points(row, d) = centres[c][d] + spreads[c] * rng.normal();
    }
  }
  for (int i = 0; i < scattered; ++i, ++row) {
    points.row(row) << 0.2 + 0.5 * rng.uniform(), -0.3 + 0.6 * rng.uniform(),
        0.1 + 0.4 * rng.uniform();
  }
  return points;
}

}  // namespace tandem::test
