#include "tandem/steering/waiting_frames.hpp"

#include <gtest/gtest.h>

#include "tandem/core/error.hpp"

namespace tandem {
namespace {

TEST(WaitingFrames, HandWorkedRunsAtTenHertz) {
  // frames 0-11 still (1.1 s); 12-14 moving at 0.1 m/s; 14-19 still (0.5 s: too short);
  // a 2 cm jump to frame 20; 20-35 creeping at 5 mm/s (1.5 s), which still counts as waiting
  std::vector<double> x;
  for (int i = 0; i <= 11; ++i) x.push_back(0.0);
  for (int i = 1; i <= 3; ++i) x.push_back(0.01 * i);
  for (int i = 0; i < 5; ++i) x.push_back(0.03);
  x.push_back(0.05);
  for (int i = 0; i < 15; ++i) x.push_back(0.05 + 0.0005 * i);  // 5 mm/s: still counts as waiting
  const auto n = static_cast<Eigen::Index>(x.size());
  Eigen::VectorXd t(n);
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    t[i] = 0.1 * static_cast<double>(i);
    p(i, 0) = x[static_cast<std::size_t>(i)];
  }
  const std::vector<int> frames = waiting_frames(t, p, WaitingConfig{});
  std::vector<int> expected;
  for (int i = 0; i <= 11; ++i) expected.push_back(i);   // 0.0 .. 1.1 s
  for (int i = 20; i <= 35; ++i) expected.push_back(i);  // 2.0 .. 3.5 s
  EXPECT_EQ(frames, expected);
}

TEST(WaitingFrames, ThresholdsAreConfigurable) {
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(11, 0.0, 1.0);
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(11, 3);
  p.col(2) = 0.02 * t;  // 2 cm/s
  EXPECT_TRUE(waiting_frames(t, p, WaitingConfig{}).empty());
  EXPECT_EQ(waiting_frames(t, p, WaitingConfig{0.03, 1.0}).size(), 11u);
  EXPECT_TRUE(waiting_frames(t, p, WaitingConfig{0.03, 1.5}).empty());
  EXPECT_THROW((void)waiting_frames(t, p, WaitingConfig{0.0, 1.0}), ConfigError);
  EXPECT_THROW((void)waiting_frames(t, Eigen::MatrixXd::Zero(11, 2), WaitingConfig{}), DataError);
  t[5] = t[4];
  EXPECT_THROW((void)waiting_frames(t, p, WaitingConfig{}), DataError);
}

}  // namespace
}  // namespace tandem
