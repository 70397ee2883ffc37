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

TEST(Bid, HandWorkedChoice) {
  // prior at x = 0; strong samples at x = 0.1, 0.2, 0.9, 1.0 (N = 4, modes 2: M = 2 kept, the
  // two closest to the prior, each one's nearest other kept sample at 0.1): L_B = 0.1, 0.2, so
  // the sample at 0.1 wins without a weak policy
  const std::vector<ActionChunk> strong{constant_x(4, 0.1), constant_x(4, 0.9), constant_x(4, 0.2),
                                        constant_x(4, 1.0)};
  BidConfig config;
  config.samples = 4;
  config.modes = 2;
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
  for (int round = 0; round < 5; ++round) {
    const std::vector<ActionChunk> strong = random_chunks(15, 16, 0.1);
    const std::vector<ActionChunk> weak = random_chunks(15, 16, 0.2);
    const ActionChunk prior = random_chunks(1, 10, 0.1).front();  // the plan covers 10 steps
    const BidChoice c = bid_select(strong, weak, prior, config);
    const nlohmann::json answer = test::run_oracle({{"op", "bid"},
                                                    {"strong", chunks_json(strong)},
                                                    {"weak", chunks_json(weak)},
                                                    {"prior", test::to_json_rows(prior)},
                                                    {"modes", 3},
                                                    {"decay", 0.5}});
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
