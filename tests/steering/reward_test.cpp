#include "tandem/steering/reward.hpp"

#include <gtest/gtest.h>

#include "tandem/core/error.hpp"
#include "tandem/steering/basin_pull.hpp"

namespace tandem {
namespace {

double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// one basin at the origin with R = 5 cm: m = max(0.05 - 0.04, 0.025) = 0.025
BasinReward reward() { return BasinReward(Basins(0.05, {{{0, 0, 0}, 0.05, 10}}), RewardConfig{}); }

TEST(Reward, MidpointRule) {
  EXPECT_DOUBLE_EQ(reward().midpoint(0), 0.025);
  const BasinReward wide(Basins(0.1, {{{0, 0, 0}, 0.10, 10}}), RewardConfig{});
  EXPECT_DOUBLE_EQ(wide.midpoint(0), 0.06);  // R - 4/k
  EXPECT_NEAR(wide.phi({0.10, 0, 0}, 0), sigmoid(-4.0), 1e-15);
  EXPECT_NEAR(wide.phi({0, 0, 0}, 0), sigmoid(6.0), 1e-15);
}

TEST(Reward, HandWorkedTerms) {
  const BasinReward r = reward();
  EXPECT_NEAR(r.phi({0.0, 0.0, 0.0}, 0), sigmoid(2.5), 1e-15);
  EXPECT_NEAR(r.phi({0.0, 0.03, 0.0}, 0), sigmoid(-0.5), 1e-15);
  EXPECT_EQ(r.phi({0.0, 0.0, 0.0501}, 0), 0.0);  // outside R
  const RewardTerms t = r.evaluate({0.0, 0.04, 0.0}, {0.01, 0.0, 0.0}, 0);
  EXPECT_NEAR(t.curr, sigmoid(-100 * (0.01 - 0.025)), 1e-15);
  EXPECT_NEAR(t.traj, sigmoid(-100 * (0.04 - 0.025)), 1e-15);
  EXPECT_NEAR(t.drift, std::exp(-2.0 * 0.03), 1e-15);
  EXPECT_NEAR(t.total(), t.curr * t.traj * t.drift, 0.0);
  // moving toward the basin is not penalised
  EXPECT_EQ(r.evaluate({0.0, 0.0, 0.0}, {0.02, 0.0, 0.0}, 0).drift, 1.0);
  // a non-finite end scores 0
  EXPECT_EQ(r.evaluate({std::nan(""), 0, 0}, {0, 0, 0}, 0).total(), 0.0);
}

TEST(Reward, ActiveBasinIsTheNearest) {
  const Basins basins(0.05, {{{0, 0, 0}, 0.05, 10}, {{0.5, 0, 0}, 0.05, 20}});
  EXPECT_EQ(basins.at(0).center.x(), 0.5);  // sorted by support
  EXPECT_EQ(basins.nearest({0.3, 0, 0}), 0);
  EXPECT_EQ(basins.nearest({0.2, 0, 0}), 1);
  EXPECT_THROW(BasinReward(Basins(), RewardConfig{}), ConfigError);
  EXPECT_THROW(BasinReward(basins, RewardConfig{0.0, 2.0}), ConfigError);
}

TEST(BasinPull, WeightAndInterpolationHandWorked) {
  const std::vector<RewardTerms> particles = {{0.8, 0.5, 0.9}, {0.8, 0.9, 0.5}, {0.8, 0.7, 1.0}};
  // max traj * drift = 0.7
  EXPECT_NEAR(pull_weight(particles, 0.05), 0.8 * std::pow(0.7, 0.05), 1e-15);
  EXPECT_EQ(pull_weight(std::vector<RewardTerms>{{0.0, 1.0, 1.0}}, 0.05), 0.0);
  EXPECT_EQ(pull_weight(std::vector<RewardTerms>{{0.9, 0.0, 1.0}}, 0.05), 0.0);
  EXPECT_EQ(pull_weight({}, 0.05), 0.0);

  ActionChunk chunk = ActionChunk::Zero(2, kStateDim);
  chunk.row(0) << 0.02, 0.0, 0.0, 0.1, 0.2, 0.3, 0.9, 0.4;
  chunk.row(1) << 0.04, 0.02, 0.0, 0.1, 0.2, 0.3, 0.9, 0.5;
  RobotState ref;
  ref.pose.position = {0.5, 0.0, 0.3};
  const Eigen::Vector3d basin(0.5, 0.0, 0.3);  // the robot sits on the basin
  const ActionChunk pulled = apply_pull(chunk, ActionMask::delta_position(), ref, basin, 0.5);
  EXPECT_NEAR(pulled(0, kX), 0.01, 1e-15);
  EXPECT_NEAR(pulled(1, kX), 0.02, 1e-15);
  EXPECT_NEAR(pulled(1, kY), 0.01, 1e-15);
  EXPECT_EQ(pulled.rightCols(5), chunk.rightCols(5));  // only positions move
  // a delta gripper is not a position: it passes bit for bit
  ActionMask delta_gripper({true, true, true, false, false, false, false, true});
  ActionChunk odd = chunk;
  odd(1, kGripper) = 0.1 + 0.2;  // not exactly representable after a round trip through +ref
  ref.gripper = 0.7;
  EXPECT_EQ(apply_pull(odd, delta_gripper, ref, basin, 0.3).col(kGripper), odd.col(kGripper));
  const ActionChunk full = apply_pull(chunk, ActionMask::delta_position(), ref, basin, 1.0);
  EXPECT_NEAR(full.leftCols(3).cwiseAbs().maxCoeff(), 0.0, 1e-15);
  EXPECT_EQ(apply_pull(chunk, ActionMask::delta_position(), ref, basin, 0.0), chunk);
}

}  // namespace
}  // namespace tandem
