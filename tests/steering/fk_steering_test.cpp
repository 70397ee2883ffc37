#include "tandem/steering/fk_steering.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tandem/core/error.hpp"
#include "tandem/steering/basin_pull.hpp"
#include "tandem/steering/mixture_flow_sampler.hpp"

namespace tandem {
namespace {

// The robot waits at B = (0.45, 0.2, 0.25), R = 3 cm. The policy's chunks stay (80 %) or leak a
// hand-over motion of 16 cm (20 %).
const Eigen::Vector3d kBasin(0.45, 0.20, 0.25);

Basins basins() { return Basins(0.03, {{kBasin, 0.03, 100}}); }

MixtureFlowSampler leaky_policy(int steps = 10) {
  return MixtureFlowSampler::stay_or_move(0.8, {0.0, 0.15, 0.05}, 0.003, 16, steps);
}

RobotState at(const Eigen::Vector3d& p) {
  RobotState s;
  s.pose.position = p;
  return s;
}

int count_moves(const FkSteering& steering, MixtureFlowSampler& policy, const RobotState& state,
                int calls) {
  int moves = 0;
  for (int call = 0; call < calls; ++call) {
    Rng rng(static_cast<std::uint64_t>(call));
    moves += policy.nearest_component(steering.sample(policy, state, rng).chunk) == 1 ? 1 : 0;
  }
  return moves;
}

SteeringConfig unsteered() {
  SteeringConfig c;
  c.steer = false;
  c.pull = false;
  return c;
}

TEST(MixtureFlowSampler, ClosedFormVelocityReproducesTheMixture) {
  // with fine Euler steps the sampler draws the mixture's 20 % "move" share (binomial sd 0.9 %)
  MixtureFlowSampler fine = leaky_policy(200);
  int moves = 0;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    Rng rng(static_cast<std::uint64_t>(i));
    moves += fine.nearest_component(sample_base(fine, rng)) == 1 ? 1 : 0;
  }
  EXPECT_NEAR(moves / static_cast<double>(n), 0.20, 0.03);
  // at t = 1 the predicted clean chunk is the mixture mean, whatever the particle
  MixtureFlowSampler policy = leaky_policy();
  Rng rng(3);
  const ParticleBatch x = policy.prior(2, rng);
  const std::vector<ActionChunk> x_hat = policy.clean(x, policy.predict(x, 10), 10);
  const double expected_end_y = 0.2 * 0.15;
  EXPECT_NEAR(x_hat[0](15, kY), expected_end_y, 1e-12);
  EXPECT_NEAR(x_hat[1](15, kY), expected_end_y, 1e-12);
}

TEST(FkSteering, PotentialsTelescopeToTheTerminalTilt) {
  MixtureFlowSampler policy = leaky_policy();
  const FkSteering steering(basins(), SteeringConfig{});
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    Rng rng(seed);
    const SteeringResult r = steering.sample(policy, at(kBasin), rng);
    ASSERT_EQ(r.lineage_log_potential.size(), 16u);
    EXPECT_EQ(r.resamplings, 10);
    for (std::size_t l = 0; l < 16; ++l) {
      // prod_tau G_tau = exp(lambda r(x_0)) along each surviving lineage
      EXPECT_NEAR(r.lineage_log_potential[l], 2.0 * r.final_terms[l].total(), 1e-12) << l;
    }
  }
}

TEST(FkSteering, OutsideTheBasinItIsExactlyTheBasePolicy) {
  MixtureFlowSampler policy = leaky_policy();
  const FkSteering steering(basins(), SteeringConfig{});
  const RobotState outside = at(kBasin + Eigen::Vector3d(0.0, 0.0, 0.031));
  for (std::uint64_t seed = 0; seed < 50; ++seed) {
    Rng steered_rng(seed);
    Rng base_rng(seed);
    const SteeringResult r = steering.sample(policy, outside, steered_rng);
    const ActionChunk base = sample_base(policy, base_rng);
    ASSERT_EQ(r.chunk, base);  // bit-identical
    EXPECT_EQ(r.pull_weight, 0.0);
    EXPECT_EQ(r.chosen.curr, 0.0);
    EXPECT_EQ(steered_rng.uniform(), base_rng.uniform());  // the same draws were consumed
  }
}

TEST(FkSteering, CutsLeakedMovesFromAboutTwentyToUnderTwoPercent) {
  MixtureFlowSampler policy = leaky_policy();
  const int calls = 1000;
  const int base = count_moves(FkSteering(basins(), unsteered()), policy, at(kBasin), calls);
  const int steered =
      count_moves(FkSteering(basins(), SteeringConfig{}), policy, at(kBasin), calls);
  // 10 Euler steps draw "move" 17.6 % of the time (20 % with 200 steps, see above)
  EXPECT_GT(base, 140);
  EXPECT_LT(base, 230);
  EXPECT_LT(steered, 20);
  // steering alone (no pull) already does it: the pull only moves the chosen chunk's positions
  SteeringConfig steer_only;
  steer_only.pull = false;
  EXPECT_LT(count_moves(FkSteering(basins(), steer_only), policy, at(kBasin), calls), 20);
}

TEST(FkSteering, LeavesTheShareUnchangedWhenTheRobotStartsOutsideTheBasin) {
  MixtureFlowSampler policy = leaky_policy();
  const RobotState outside = at(kBasin + Eigen::Vector3d(0.04, 0.0, 0.0));
  const int base = count_moves(FkSteering(basins(), unsteered()), policy, outside, 1000);
  const int steered = count_moves(FkSteering(basins(), SteeringConfig{}), policy, outside, 1000);
  EXPECT_EQ(steered, base);
  EXPECT_GT(base, 140);
}

TEST(FkSteering, TheParticlePathOutsideTheBasinIsUniformAndMatchesTheBase) {
  // with the shortcut off, M particles run with all-zero rewards: uniform resampling, an
  // arbitrary pick, no pull; the chosen chunks are distributed as base samples
  MixtureFlowSampler policy = leaky_policy();
  SteeringConfig full;
  full.base_outside_basin = false;
  const FkSteering steering(basins(), full);
  const RobotState outside = at(kBasin + Eigen::Vector3d(0.04, 0.0, 0.0));
  int moves = 0;
  const int calls = 1000;
  for (int call = 0; call < calls; ++call) {
    Rng rng(static_cast<std::uint64_t>(call) + 5000);
    const SteeringResult r = steering.sample(policy, outside, rng);
    ASSERT_EQ(r.final_terms.size(), 16u);
    ASSERT_EQ(r.resamplings, 10);
    ASSERT_EQ(r.pull_weight, 0.0);
    for (const RewardTerms& t : r.final_terms) ASSERT_EQ(t.total(), 0.0);
    moves += policy.nearest_component(r.chunk) == 1 ? 1 : 0;
  }
  const int base = count_moves(FkSteering(basins(), unsteered()), policy, outside, calls);
  // two binomial(1000, ~0.18) counts: their difference has sd ~ 17
  EXPECT_NEAR(moves, base, 55);
}

// A sampler with one step whose M particles are fixed chunks ending at known distances from the
// basin: the resampling frequencies can be computed by hand.
class FixedParticles final : public Sampler {
 public:
  explicit FixedParticles(std::vector<double> end_offsets) : offsets_(std::move(end_offsets)) {}
  int steps() const override { return 1; }
  int horizon() const override { return 1; }
  ActionMask mask() const override { return ActionMask::delta_position(); }
  ParticleBatch prior(int particles, Rng&) override {
    ParticleBatch x = ParticleBatch::Zero(particles, kStateDim);
    for (int l = 0; l < particles; ++l) x(l, kZ) = offsets_[static_cast<std::size_t>(l)];
    return x;
  }
  ParticleBatch predict(const ParticleBatch& x, int) override { return x; }
  std::vector<ActionChunk> clean(const ParticleBatch& x, const ParticleBatch&, int) override {
    return decode(x);
  }
  void step(ParticleBatch&, const ParticleBatch&, int, Rng&) override {}
  std::vector<ActionChunk> decode(const ParticleBatch& x) override {
    std::vector<ActionChunk> chunks;
    for (Eigen::Index l = 0; l < x.rows(); ++l) chunks.emplace_back(x.row(l));
    return chunks;
  }

 private:
  std::vector<double> offsets_;
};

TEST(FkSteering, ResamplingFrequenciesAreTheTiltedWeights) {
  // four particles ending 0, 1, 2 and 4 cm above the basin centre (R = 3 cm); the robot is at
  // the centre, so r_l = phi(0) phi(d_l) exp(-2 d_l) and the weights are exp(lambda r_l)
  const std::vector<double> offsets = {0.0, 0.01, 0.02, 0.04};
  FixedParticles sampler(offsets);
  SteeringConfig config;
  config.particles = 4;
  config.pull = false;
  const FkSteering steering(basins(), config);
  std::vector<double> expected;
  double total = 0.0;
  for (double d : offsets) {
    const RewardTerms t = steering.reward().evaluate(kBasin + Eigen::Vector3d(0, 0, d), kBasin, 0);
    expected.push_back(std::exp(2.0 * t.total()));
    total += expected.back();
  }
  std::vector<int> counts(4, 0);
  const int calls = 20000;
  for (int call = 0; call < calls; ++call) {
    Rng rng(static_cast<std::uint64_t>(call));
    const SteeringResult r = steering.sample(sampler, at(kBasin), rng);
    for (const RewardTerms& t : r.final_terms) {
      // identify each surviving particle's ancestor by its reward
      for (std::size_t l = 0; l < 4; ++l) {
        if (std::abs(t.total() - std::log(expected[l]) / 2.0) < 1e-12) ++counts[l];
      }
    }
  }
  for (std::size_t l = 0; l < 4; ++l) {
    const double p = expected[l] / total;
    const double n = 4.0 * calls;
    EXPECT_NEAR(counts[l] / n, p, 5.0 * std::sqrt(p * (1 - p) / n)) << "particle " << l;
  }
  EXPECT_GT(expected[0] / total, 0.35);  // the tilt is visible: particle 0 is favoured
}

TEST(FkSteering, RejectsANonFiniteCurrentPosition) {
  MixtureFlowSampler policy = leaky_policy();
  const FkSteering steering(basins(), SteeringConfig{});
  Rng rng(0);
  EXPECT_THROW((void)steering.sample(policy, at({std::nan(""), 0.2, 0.25}), rng), DataError);
}

TEST(FkSteering, PullDrawsTheChosenChunkTowardTheBasin) {
  MixtureFlowSampler policy = leaky_policy();
  SteeringConfig no_pull;
  no_pull.pull = false;
  const RobotState state = at(kBasin + Eigen::Vector3d(0.01, 0.0, 0.0));
  Rng a(7);
  Rng b(7);
  const SteeringResult plain = FkSteering(basins(), no_pull).sample(policy, state, a);
  const SteeringResult pulled = FkSteering(basins(), SteeringConfig{}).sample(policy, state, b);
  std::vector<RewardTerms> terms = plain.final_terms;
  const double w = pull_weight(terms, 0.05);
  EXPECT_GT(w, 0.5);
  EXPECT_DOUBLE_EQ(pulled.pull_weight, w);
  // pos~ = (1 - w) pos + w B for every step
  for (int h = 0; h < 16; ++h) {
    const Eigen::Vector3d p = absolute_position(plain.chunk, h, policy.mask(), state);
    const Eigen::Vector3d q = absolute_position(pulled.chunk, h, policy.mask(), state);
    EXPECT_TRUE(q.isApprox((1 - w) * p + w * kBasin, 1e-12)) << h;
  }
  EXPECT_EQ(pulled.chunk.rightCols(5), plain.chunk.rightCols(5));
}

TEST(FkSteering, SeededAndReproducible) {
  MixtureFlowSampler policy = leaky_policy();
  const FkSteering steering(basins(), SteeringConfig{});
  Rng a(123);
  Rng b(123);
  Rng c(124);
  const ActionChunk first = steering.sample(policy, at(kBasin), a).chunk;
  EXPECT_EQ(first, steering.sample(policy, at(kBasin), b).chunk);
  EXPECT_NE(first, steering.sample(policy, at(kBasin), c).chunk);
}

TEST(FkSteering, ResamplingScheduleOptions) {
  MixtureFlowSampler policy = leaky_policy();
  SteeringConfig every_third;
  every_third.resample_every = 3;  // steps 10, 7, 4, 1
  Rng rng(1);
  const SteeringResult r = FkSteering(basins(), every_third).sample(policy, at(kBasin), rng);
  EXPECT_EQ(r.resamplings, 4);
  for (std::size_t l = 0; l < 16; ++l) {
    EXPECT_NEAR(r.lineage_log_potential[l], 2.0 * r.final_terms[l].total(), 1e-12);
  }
  SteeringConfig ess;
  ess.ess_fraction = 0.5;
  int total = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    Rng s(seed);
    total += FkSteering(basins(), ess).sample(policy, at(kBasin), s).resamplings;
  }
  EXPECT_LT(total, 20 * 10);  // uniform weights (ESS = M) skip resampling
}

TEST(Resampling, WeightGuards) {
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> w = normalized_weights(std::vector<double>{0.0, std::log(3.0), nan});
  EXPECT_NEAR(w[0], 0.25, 1e-15);
  EXPECT_NEAR(w[1], 0.75, 1e-15);
  EXPECT_EQ(w[2], 0.0);
  for (double v : normalized_weights(std::vector<double>{nan, nan, -inf, -inf})) EXPECT_EQ(v, 0.25);
  const std::vector<double> big = normalized_weights(std::vector<double>{1000.0, 1000.0});
  EXPECT_EQ(big[0], 0.5);
}

TEST(Resampling, MultinomialFrequenciesFollowTheWeights) {
  Rng rng(77);
  const std::vector<double> w = {0.1, 0.0, 0.6, 0.3};
  std::vector<int> counts(4, 0);
  const int n = 100000;
  for (int a : multinomial_resample(w, n, rng)) ++counts[static_cast<std::size_t>(a)];
  EXPECT_EQ(counts[1], 0);
  EXPECT_NEAR(counts[0], 10000, 500);  // > 5 sd
  EXPECT_NEAR(counts[2], 60000, 800);
  EXPECT_NEAR(counts[3], 30000, 750);
}

TEST(SteeringConfig, ValidatesEveryField) {
  SteeringConfig c;
  EXPECT_NO_THROW(c.validate());
  c.particles = 0;
  EXPECT_THROW(c.validate(), ConfigError);
  c = SteeringConfig{};
  c.p = 1.5;
  EXPECT_THROW(c.validate(), ConfigError);
  c = SteeringConfig{};
  c.lambda = -1.0;
  EXPECT_THROW(c.validate(), ConfigError);
  c = SteeringConfig{};
  c.ess_fraction = 2.0;
  EXPECT_THROW(c.validate(), ConfigError);
  c = SteeringConfig{};
  c.resample_every = 0;
  EXPECT_THROW(c.validate(), ConfigError);
}

TEST(FkSteering, BestOfNPicksTheChunkThatStaysAndPullsItTowardTheBasin) {
  const RobotState robot = at(kBasin + Eigen::Vector3d(0.004, 0.0, 0.0));
  // absolute chunks: one that stays near the robot, one that leaves the basin along y
  const auto straight = [&](const Eigen::Vector3d& end) {
    ActionChunk c = ActionChunk::Zero(16, kStateDim);
    for (int h = 0; h < 16; ++h) {
      c.row(h).head<3>() = (robot.pose.position + (end - robot.pose.position) * (h + 1) / 16.0);
      c(h, 6) = 1.0;  // qw
      c(h, 7) = 1.0;  // gripper
    }
    return c;
  };
  const std::vector<ActionChunk> candidates = {straight(kBasin + Eigen::Vector3d(0, 0.15, 0)),
                                               straight(kBasin + Eigen::Vector3d(0.006, 0, 0))};
  SteeringConfig config;
  config.pull = true;
  const FkSteering steering(basins(), config);
  const SteeringResult r = steering.best_of(candidates, ActionMask(), robot);
  EXPECT_EQ(r.chosen_particle, 1);
  EXPECT_EQ(r.active_basin, 0);
  ASSERT_EQ(r.final_terms.size(), 2u);
  EXPECT_EQ(r.final_terms[0].traj, 0.0);  // its end lies outside R_j
  EXPECT_GT(r.final_terms[1].total(), 0.1);
  // w = r_curr (max_l r_traj r_drift)^p, and pos(a~) = (1 - w) pos(a) + w B_j (paper App. C)
  const RewardTerms& t = r.final_terms[1];
  const double w = t.curr * std::pow(t.traj * t.drift, config.p);
  EXPECT_NEAR(r.pull_weight, w, 1e-12);
  for (int h = 0; h < 16; ++h) {
    const Eigen::Vector3d expected =
        (1.0 - w) * candidates[1].row(h).head<3>().transpose() + w * kBasin;
    EXPECT_LT((r.chunk.row(h).head<3>().transpose() - expected).norm(), 1e-12) << h;
    EXPECT_EQ(r.chunk.row(h).tail<5>(), candidates[1].row(h).tail<5>()) << h;
  }
  EXPECT_THROW((void)steering.best_of({}, ActionMask(), robot), ConfigError);
  EXPECT_THROW((void)steering.best_of(candidates, ActionMask(), at(Eigen::Vector3d(NAN, 0.0, 0.0))),
               DataError);
  // another chooser (BID) committing the candidate that leaves: no reward, and w is the same
  // because the pull weight comes from every candidate's terms, not the chosen one's
  const SteeringResult scored = steering.score_candidates(candidates, ActionMask(), robot);
  EXPECT_EQ(scored.final_terms[1].total(), r.final_terms[1].total());
  const SteeringResult leaving = steering.choose(scored, 0, ActionMask(), robot);
  EXPECT_EQ(leaving.chosen_particle, 0);
  EXPECT_EQ(leaving.chosen.total(), 0.0);
  EXPECT_NEAR(leaving.pull_weight, w, 1e-12);
  const Eigen::Vector3d end = candidates[0].row(15).head<3>().transpose();
  EXPECT_LT((leaving.chunk.row(15).head<3>().transpose() - ((1.0 - w) * end + w * kBasin)).norm(),
            1e-12);
  EXPECT_THROW((void)steering.choose(scored, 2, ActionMask(), robot), ConfigError);
}

}  // namespace
}  // namespace tandem
