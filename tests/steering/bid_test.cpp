#include "tandem/steering/bid.hpp"

#include <gtest/gtest.h>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

ActionChunk constant_x(int rows, double x) {
  ActionChunk c = ActionChunk::Zero(rows, kStateDim);
  c.col(kX).setConstant(x);
  return c;
}

nlohmann::json chunks_json(const std::vector<ActionChunk>& chunks) {
  nlohmann::json out = nlohmann::json::array();
  for (const ActionChunk& c : chunks) out.push_back(test::to_json_rows(c));
  return out;
}

// strong samples at x = 0.1, 0.9, 0.2, 1.0 (N = 4) with 2 modes: M = 2 kept
std::vector<ActionChunk> four_samples() {
  return {constant_x(4, 0.1), constant_x(4, 0.9), constant_x(4, 0.2), constant_x(4, 1.0)};
}

BidConfig two_modes() {
  BidConfig config;
  config.samples = 4;
  config.modes = 2;
  return config;
}

TEST(Bid, HandWorkedChoice) {
  // prior at x = 0; of four_samples the two closest to the prior are kept, each one's nearest
  // other kept sample at 0.1: L_B = 0.1, 0.2, so the sample at 0.1 wins without a weak policy
  const std::vector<ActionChunk> strong = four_samples();
  BidConfig config = two_modes();
  BidChoice c = bid_select(strong, {}, constant_x(4, 0.0), config);
  EXPECT_EQ(c.chosen, 0);
  EXPECT_EQ(c.kept, (std::vector<int>{0, 2}));
  EXPECT_NEAR(c.loss[0], 0.1 + 0.1, 1e-12);
  EXPECT_NEAR(c.loss[1], 0.2 + 0.1, 1e-12);
  // samples at x = +0.1 and -0.1 tie (L_B 0.1, positive 0.2); a weak policy sampling +0.1 makes
  // that one the worse: loss 0.3 - 0 against 0.3 - 0.2
  const std::vector<ActionChunk> pair{constant_x(4, 0.1), constant_x(4, 0.9), constant_x(4, -0.1),
                                      constant_x(4, 1.0)};
  EXPECT_EQ(bid_select(pair, {}, constant_x(4, 0.0), config).chosen, 0);
  c = bid_select(pair, {constant_x(4, 0.1), constant_x(4, 0.1)}, constant_x(4, 0.0), config);
  EXPECT_EQ(c.chosen, 2);
  EXPECT_NEAR(c.loss[0], 0.3, 1e-12);
  EXPECT_NEAR(c.loss[1], 0.1, 1e-12);
  // no prior: every sample is kept and none has a backward term
  c = bid_select(strong, {}, ActionChunk(0, kStateDim), config);
  EXPECT_EQ(c.kept.size(), 4U);
  EXPECT_EQ(c.backward, std::vector<double>(4, 0.0));
  EXPECT_THROW((void)bid_select({}, {}, ActionChunk(0, kStateDim), config), ConfigError);
  config.modes = 5;
  EXPECT_THROW((void)bid_select(strong, {}, ActionChunk(0, kStateDim), config), ConfigError);
}

TEST(Bid, TheBasinRewardOutweighsCoherenceInsideTheBasin) {
  // the hand-worked case above: kept {0, 2} with losses 0.2 and 0.3; rewards 0.2 and 0.9 add
  // 1 m x (0.9 - 0.2) = 0.7 to the first, so the second wins; equal rewards change nothing
  const std::vector<ActionChunk> strong = four_samples();
  BidConfig config = two_modes();
  const std::vector<double> reward{0.2, 1.0, 0.9, 1.0};
  BidChoice c = bid_select(strong, {}, constant_x(4, 0.0), config, reward);
  EXPECT_EQ(c.chosen, 2);
  EXPECT_NEAR(c.loss[0], 0.2 + 0.7, 1e-12);
  EXPECT_NEAR(c.loss[1], 0.3, 1e-12);
  c = bid_select(strong, {}, constant_x(4, 0.0), config, std::vector<double>(4, 0.0));
  EXPECT_EQ(c.chosen, 0);
  EXPECT_NEAR(c.loss[0], 0.2, 1e-12);
  config.basin_weight = 0.1;  // 0.07 no longer outweighs the 0.1 of coherence
  EXPECT_EQ(bid_select(strong, {}, constant_x(4, 0.0), config, reward).chosen, 0);
  EXPECT_THROW((void)bid_select(strong, {}, constant_x(4, 0.0), config, std::vector<double>(3)),
               ConfigError);
  config.basin_weight = -1.0;
  EXPECT_THROW(config.validate(), ConfigError);
}

TEST(Bid, MatchesANumpyPortOfTheAuthorsSelection) {
  Rng rng(11);
  const auto random_chunks = [&](int n, int rows, double spread) {
    std::vector<ActionChunk> out;
    for (int i = 0; i < n; ++i) {
      ActionChunk c(rows, kStateDim);
      for (Eigen::Index k = 0; k < c.size(); ++k) c.data()[k] = spread * rng.normal();
      out.push_back(c);
    }
    return out;
  };
  BidConfig config;  // N = 15, 3 modes, rho = 0.5
  config.basin_weight = 0.3;
  for (int round = 0; round < 6; ++round) {
    const std::vector<ActionChunk> strong = random_chunks(15, 16, 0.1);
    const std::vector<ActionChunk> weak = random_chunks(15, 16, 0.2);
    const ActionChunk prior = random_chunks(1, 10, 0.1).front();  // the plan covers 10 steps
    std::vector<double> reward;  // odd rounds: with the basin criterion
    if (round % 2 == 1) {
      for (int i = 0; i < 15; ++i) reward.push_back(rng.uniform());
    }
    const BidChoice c = bid_select(strong, weak, prior, config, reward);
    const nlohmann::json answer = test::run_oracle({{"op", "bid"},
                                                    {"strong", chunks_json(strong)},
                                                    {"weak", chunks_json(weak)},
                                                    {"prior", test::to_json_rows(prior)},
                                                    {"modes", 3},
                                                    {"decay", 0.5},
                                                    {"reward", reward},
                                                    {"basin_weight", 0.3}});
    EXPECT_EQ(c.chosen, answer["chosen"].get<int>()) << "round " << round;
    const std::vector<double> backward = answer["backward"];
    const std::vector<double> loss = answer["loss"];
    ASSERT_EQ(c.loss.size(), loss.size());
    for (std::size_t i = 0; i < backward.size(); ++i)
      EXPECT_NEAR(c.backward[i], backward[i], 1e-12);
    for (std::size_t i = 0; i < loss.size(); ++i) EXPECT_NEAR(c.loss[i], loss[i], 1e-12);
  }
}

}  // namespace
}  // namespace tandem
