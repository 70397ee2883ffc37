#include "tandem/control/aligner.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace tandem {
namespace {

// a chunk whose positions run through `xs` along x (y, z fixed), absolute
ActionChunk along_x(const std::vector<double>& xs) {
  ActionChunk c = ActionChunk::Zero(static_cast<Eigen::Index>(xs.size()), kStateDim);
  for (std::size_t h = 0; h < xs.size(); ++h) {
    c(static_cast<Eigen::Index>(h), kX) = xs[h];
    c(static_cast<Eigen::Index>(h), kY) = 0.2;
    c(static_cast<Eigen::Index>(h), kZ) = 0.3;
  }
  return c;
}

TEST(Aligner, PicksTheActionNearestThePreviousCommand) {
  // distances to 0.012: 0.012, 0.002, 0.008 -> t_s* = 2
  EXPECT_EQ(align_chunk(along_x({0.00, 0.01, 0.02, 0.03}), {0.012, 0.2, 0.3}, 3), 2);
  // the chunk starts behind the robot by one step: 0.02, 0.01, 0.00, 0.01 -> nearest is t_s = 1
  EXPECT_EQ(align_chunk(along_x({0.02, 0.03, 0.04, 0.05}), {0.018, 0.2, 0.3}, 3), 1);
}

TEST(Aligner, AChunkPassingThePreviousPoseTwiceTakesTheFirstPass) {
  // positions 0, 1, 2, 1, 0 cm pass the previous command (1 cm) at t_s = 2 and t_s = 4; the tie
  // goes to the smallest t_s, with or without the truncation limit
  const ActionChunk chunk = along_x({0.000, 0.010, 0.020, 0.010, 0.000, 0.000});
  EXPECT_EQ(align_chunk(chunk, {0.010, 0.2, 0.3}, 5), 2);
  EXPECT_EQ(align_chunk(chunk, {0.010, 0.2, 0.3}, 3), 2);
  // slightly nearer the second pass: without the limit it would win (t_s = 4), k = 3 stops it
  EXPECT_EQ(align_chunk(along_x({0.000, 0.0100, 0.020, 0.0101, 0.0}), {0.0101, 0.2, 0.3}, 5), 4);
  EXPECT_EQ(align_chunk(along_x({0.000, 0.0100, 0.020, 0.0101, 0.0}), {0.0101, 0.2, 0.3}, 3), 2);
}

TEST(Aligner, BestIndexBeyondKStaysWithinK) {
  // the nearest action is the 6th, but truncation is limited to k = 3
  const ActionChunk chunk = along_x({0.00, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06});
  EXPECT_EQ(align_chunk(chunk, {0.05, 0.2, 0.3}, 3), 3);
  EXPECT_EQ(align_chunk(chunk, {0.05, 0.2, 0.3}, 7), 6);
  // k longer than the chunk is capped at its length
  EXPECT_EQ(align_chunk(along_x({0.0, 0.01}), {0.05, 0.2, 0.3}, 3), 2);
}

TEST(Aligner, UsesAllThreeAxes) {
  ActionChunk chunk = ActionChunk::Zero(3, kStateDim);
  chunk.row(0).head<3>() << 0.0, 0.0, 0.0;
  chunk.row(1).head<3>() << 0.0, 0.03, 0.0;               // 3 cm along y
  chunk.row(2).head<3>() << 0.02, 0.0, 0.02;              // 2.83 cm
  EXPECT_EQ(align_chunk(chunk, {0.0, 0.0, 0.05}, 3), 3);  // 5, 5.83, 3.6 cm
}

TEST(Aligner, NonFiniteRowsNeverWin) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(align_chunk(along_x({0.0, nan, 0.05}), {0.011, 0.2, 0.3}, 3), 1);
  EXPECT_EQ(align_chunk(along_x({nan, nan, nan}), {0.0, 0.2, 0.3}, 3), 1);
}

}  // namespace
}  // namespace tandem
