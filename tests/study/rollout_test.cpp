// The closed loop with scripted stand-in policies: exact executed trajectories and event labels.

#include "tandem/study/rollout.hpp"

#include <gtest/gtest.h>

#include "oracle.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/control/aligner.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/study/people_report.hpp"

namespace tandem {
namespace {

// Returns delta chunks a_h = (step * h, 0, 0) and remembers the state each request saw.
class RampPolicy final : public ChunkPolicy {
 public:
  explicit RampPolicy(double step) : step_(step) {}
  [[nodiscard]] ActionMask mask() const override { return ActionMask::delta_position(); }
  [[nodiscard]] int horizon() const override { return 16; }
  ChunkDecision decide(const std::deque<ObservationFrame>& history, const ChunkContext&,
                       Rng&) override {
    const RobotState& now = history.back().robot;
    references.push_back(now);
    ChunkDecision d;
    d.chunk = ActionChunk::Zero(16, kStateDim);
    for (int h = 1; h <= 16; ++h) {
      d.chunk(h - 1, kX) = step_ * h;
      d.chunk(h - 1, kQw) = 1.0;
      d.chunk(h - 1, kGripper) = now.gripper;
    }
    d.reward = 0.25 * static_cast<double>(references.size());
    return d;
  }
  std::vector<RobotState> references;

 private:
  double step_;
};

TEST(Rollout, ExecutesExactlyTheAlignedFirstTaActionsOfEachChunk) {
  for (const int t_exec : {4, 8}) {
    RampPolicy policy(0.004);
    RolloutConfig config;
    config.env.task = "mini-chair";
    config.env.time_limit = 4.0;
    config.executor.t_exec = t_exec;
    config.executor.speed = 1.5;
    Rollout rollout(config, policy);
    Rng rng(1);
    const RolloutEpisode ep = rollout.run(3, rng);
    // an independent replay of Eq. 3 and T_a from the states the policy saw
    std::vector<Eigen::Vector3d> expected;
    for (std::size_t c = 0; c < policy.references.size(); ++c) {
      const Eigen::Vector3d ref = policy.references[c].pose.position;
      const auto pos = [&](int h) {
        return Eigen::Vector3d(ref + Eigen::Vector3d(0.004 * h, 0, 0));
      };
      int t_s = 1;
      if (c > 0) {
        double best = 1e300;
        for (int t = 1; t <= 3; ++t) {
          const double d = (pos(t) - expected.back()).norm();
          if (d < best - 1e-15) best = d, t_s = t;
        }
      }
      for (int h = t_s; h <= t_exec; ++h) expected.push_back(pos(h));
    }
    ASSERT_GE(policy.references.size(), 5U);
    // the episode ends mid-chunk: every executed command is the expected one, in order
    ASSERT_LE(ep.executed.size(), expected.size());
    ASSERT_GT(ep.executed.size(), expected.size() - static_cast<std::size_t>(t_exec));
    for (std::size_t i = 0; i < ep.executed.size(); ++i) {
      EXPECT_LT((ep.executed[i].head<3>() - expected[i]).norm(), 1e-12) << "command " << i;
    }
    // 15 actions/s at speed 1.5, each held for two 30 Hz simulator steps, all of them logged
    EXPECT_DOUBLE_EQ(rollout.env().options().control_hz, 30.0);
    const EpisodeRecord& r = ep.record;
    ASSERT_EQ((r.size() + 1) / 2, ep.executed.size());  // the last one may be cut by the limit
    for (std::size_t i = 0; i < ep.executed.size(); ++i) {
      EXPECT_FLOAT_EQ(r.actions(static_cast<Eigen::Index>(std::min(2 * i + 1, r.size() - 1)), 0),
                      static_cast<float>(ep.executed[i].x()));
    }
    EXPECT_FLOAT_EQ(r.info.at("reward")(r.info.at("reward").rows() - 1, 0),
                    0.25f * static_cast<float>(policy.references.size()));
    EXPECT_EQ(ep.chunks, static_cast<int>(policy.references.size()));
  }
}

// A sampler whose every particle is the same delta chunk: (step * h, 0, 0).
class FixedSampler final : public Sampler {
 public:
  explicit FixedSampler(double step) : chunk_(ActionChunk::Zero(16, kStateDim)) {
    for (int h = 1; h <= 16; ++h) chunk_(h - 1, kX) = step * h;
    chunk_.col(kQw).setOnes();
  }
  [[nodiscard]] int steps() const override { return 3; }
  [[nodiscard]] int horizon() const override { return 16; }
  [[nodiscard]] ActionMask mask() const override { return ActionMask::delta_position(); }
  ParticleBatch prior(int particles, Rng&) override { return ParticleBatch::Zero(particles, 1); }
  ParticleBatch predict(const ParticleBatch& x, int) override { return x; }
  std::vector<ActionChunk> clean(const ParticleBatch& x, const ParticleBatch&, int) override {
    return std::vector<ActionChunk>(static_cast<std::size_t>(x.rows()), chunk_);
  }
  void step(ParticleBatch&, const ParticleBatch&, int, Rng&) override {}
  std::vector<ActionChunk> decode(const ParticleBatch& x) override { return clean(x, x, 0); }

 private:
  ActionChunk chunk_;
};

class PulledPolicy final : public ChunkPolicy {
 public:
  PulledPolicy(double step, FkSteering steering) : sampler_(step), steering_(std::move(steering)) {}
  [[nodiscard]] ActionMask mask() const override { return ActionMask::delta_position(); }
  [[nodiscard]] int horizon() const override { return 16; }
  ChunkDecision decide(const std::deque<ObservationFrame>& history, const ChunkContext&,
                       Rng& rng) override {
    references.push_back(history.back().robot);
    ChunkDecision d = sample_decision(sampler_, &steering_, history.back().robot, rng);
    d.chunk.col(kGripper).setConstant(history.back().robot.gripper);
    return d;
  }
  std::vector<RobotState> references;

 private:
  FixedSampler sampler_;
  FkSteering steering_;
};

TEST(Rollout, PullMovesEveryExecutedTargetTowardTheBasinByTheRewardWeight) {
  RolloutConfig config;
  config.env.task = "mini-chair";
  config.env.time_limit = 3.0;
  config.executor.t_exec = 4;
  config.executor.align = false;
  sim::Env probe(config.env);
  const Eigen::Vector3d start = probe.reset(3).robot.pose.position;
  const Eigen::Vector3d basin = start + Eigen::Vector3d(0.0, 0.0, 0.01);
  constexpr double kR = 0.12, kK = 100.0, kS = 2.0, kP = 0.05;
  SteeringConfig sc;
  sc.particles = 4;
  sc.p = kP;
  PulledPolicy policy(0.003, FkSteering(Basins(0.05, {Basin{basin, kR, 50}}), sc));
  Rollout rollout(config, policy);
  Rng rng(9);
  const RolloutEpisode ep = rollout.run(3, rng);
  // the paper's reward and pull, written out: phi(d) = sigmoid(-k (d - m)), m = max(R - 4/k, R/2)
  const auto phi = [&](double d) {
    return d > kR ? 0.0 : 1.0 / (1.0 + std::exp(kK * (d - std::max(kR - 4.0 / kK, kR / 2))));
  };
  std::vector<Eigen::Vector3d> expected;
  for (const RobotState& ref : policy.references) {
    const Eigen::Vector3d x = ref.pose.position;
    const Eigen::Vector3d end = x + Eigen::Vector3d(0.003 * 16, 0, 0);
    const double d_curr = (x - basin).norm(), d_end = (end - basin).norm();
    const double drift = std::exp(-kS * std::max(0.0, d_end - d_curr));
    const double w = phi(d_curr) * std::pow(phi(d_end) * drift, kP);
    for (int h = 1; h <= 4; ++h)
      expected.push_back((1 - w) * (x + Eigen::Vector3d(0.003 * h, 0, 0)) + w * basin);
  }
  ASSERT_GE(ep.executed.size(), 20U);
  ASSERT_LE(ep.executed.size(), expected.size());
  for (std::size_t i = 0; i < ep.executed.size(); ++i)
    EXPECT_LT((ep.executed[i].head<3>() - expected[i]).norm(), 1e-9) << "command " << i;
  // the robot stays near the basin instead of drifting 4.8 cm per chunk along x
  EXPECT_LT((ep.executed.back().head<3>() - basin).norm(), 0.03);
  EXPECT_GT(ep.record.info.at("pull_weight")(ep.record.size() - 1, 0), 0.5f);
}

// Brings the held tool to the person's hand and lets go, with no signal: a false start, then a
// false commitment, then the experimenter's reset; the executor must restart after it.
class EagerPolicy final : public ChunkPolicy {
 public:
  explicit EagerPolicy(Eigen::Vector3d target) : target_(std::move(target)) {}
  [[nodiscard]] ActionMask mask() const override { return ActionMask{}; }
  [[nodiscard]] int horizon() const override { return 16; }
  ChunkDecision decide(const std::deque<ObservationFrame>& history, const ChunkContext&,
                       Rng&) override {
    const Eigen::Vector3d p = history.back().robot.pose.position;
    const bool there = (p - target_).norm() < 0.02;
    ChunkDecision d;
    d.chunk = ActionChunk::Zero(16, kStateDim);
    for (int h = 0; h < 16; ++h) {
      d.chunk.row(h).head<3>() = target_;
      d.chunk(h, kQw) = 1.0;
      d.chunk(h, kGripper) = there ? 1.0 : 0.0;
    }
    return d;
  }

 private:
  Eigen::Vector3d target_;
};

class StillPolicy final : public ChunkPolicy {
 public:
  [[nodiscard]] ActionMask mask() const override { return ActionMask::delta_position(); }
  [[nodiscard]] int horizon() const override { return 16; }
  ChunkDecision decide(const std::deque<ObservationFrame>& history, const ChunkContext&,
                       Rng&) override {
    ChunkDecision d;
    d.chunk = ActionChunk::Zero(16, kStateDim);
    d.chunk.col(kQw).setOnes();
    d.chunk.col(kGripper).setConstant(history.back().robot.gripper);
    return d;
  }
};

TEST(Rollout, IdleTrialsLabelEagerHandOversAndNothingForAStillRobot) {
  RolloutConfig config;
  config.env.task = "mini-chair";
  config.env.idle = true;
  config.env.time_limit = 12.0;
  config.executor.t_exec = 8;
  StillPolicy still;
  Rollout quiet(config, still);
  Rng rng(2);
  const RolloutEpisode calm = quiet.run(5, rng);
  EXPECT_EQ(calm.stats.false_starts, 0);
  EXPECT_EQ(calm.stats.false_commitments, 0);
  EXPECT_LT(calm.stats.path_length, 0.01);
  EXPECT_GT(calm.simulator_wall_s, 0.0);
  EXPECT_GT(calm.policy_wall_s, 0.0);

  sim::Env probe(config.env);
  (void)probe.reset(5);
  const Eigen::Vector3d point =
      probe.collaborator().handover_point(1) + Eigen::Vector3d(0, 0, 0.05);
  EagerPolicy eager(point);
  Rollout rollout(config, eager);
  const RolloutEpisode ep = rollout.run(5, rng);
  EXPECT_GE(ep.stats.false_starts, 1);
  EXPECT_GE(ep.stats.false_commitments, 1);
  EXPECT_GE(ep.resets, 1);
  EXPECT_NE(ep.record.events_json.find("false-commitment"), std::string::npos);
  EXPECT_NE(ep.record.events_json.find("false-start"), std::string::npos);
}

// StillPolicy reading the scene camera at 24 x 32: it records the image size of every request.
class SceneCameraPolicy final : public ChunkPolicy {
 public:
  [[nodiscard]] ActionMask mask() const override { return ActionMask::delta_position(); }
  [[nodiscard]] int horizon() const override { return 16; }
  [[nodiscard]] std::vector<Camera> cameras() const override { return {{"scene", 24, 32}}; }
  ChunkDecision decide(const std::deque<ObservationFrame>& history, const ChunkContext& context,
                       Rng& rng) override {
    const Image* scene = history.back().image("scene_image");
    if (!scene) throw DataError("no scene image");
    sizes.emplace_back(scene->height, scene->width);
    seen.push_back(scene->pixels);
    return still.decide(history, context, rng);
  }
  StillPolicy still;
  std::vector<std::pair<int, int>> sizes;
  std::vector<std::vector<std::uint8_t>> seen;  ///< the pixels of every request
};

TEST(Rollout, RendersAtThePolicysImageSizeAndRecordsImagesOnlyWhenAsked) {
  RolloutConfig config;
  config.env.task = "mini-chair";
  config.env.idle = true;
  config.env.time_limit = 2.0;
  config.executor.t_exec = 8;
  ASSERT_EQ(config.env.image_height, 96);  // the default the policy's size replaces
  for (const bool record : {false, true}) {
    config.record_images = record;
    SceneCameraPolicy policy;
    Rollout rollout(config, policy);
    Rng rng(1);
    const RolloutEpisode ep = rollout.run(2, rng);
    ASSERT_FALSE(policy.sizes.empty());
    for (const auto& size : policy.sizes) EXPECT_EQ(size, std::make_pair(24, 32));
    if (!record) {
      EXPECT_TRUE(ep.record.images.empty());
      continue;
    }
    ASSERT_EQ(ep.record.images.size(), 1U);
    const ImageSeries& scene = ep.record.images.at("scene_image");
    EXPECT_EQ(scene.height, 24);
    EXPECT_EQ(scene.width, 32);
    EXPECT_EQ(scene.frames(), ep.record.size());
  }
}

TEST(Rollout, RendersOnlyTheFramesThePolicyReadsWithThePixelsOfTheirTicks) {
  RolloutConfig config;
  config.env.task = "mini-chair";
  config.env.time_limit = 4.0;
  config.executor.t_exec = 8;
  std::vector<std::vector<std::uint8_t>> eager_seen;
  for (const bool defer : {false, true}) {
    config.defer_rendering = defer;
    SceneCameraPolicy policy;
    Rollout rollout(config, policy);
    Rng rng(1);
    const RolloutEpisode ep = rollout.run(2, rng);
    const auto ticks = static_cast<long>(ep.record.size());
    ASSERT_GE(ep.chunks, 4);
    if (!defer) {
      eager_seen = policy.seen;
      EXPECT_GE(ep.images_rendered, ticks);  // every tick, as a camera delivers them
      continue;
    }
    EXPECT_EQ(policy.seen, eager_seen);        // the same pixels
    EXPECT_EQ(ep.images_rendered, ep.chunks);  // one camera, the newest frame of each request
    EXPECT_LT(ep.images_rendered * 10, ticks);
  }
  // the person moved: requests saw different pictures, so equality above says something
  EXPECT_NE(eager_seen.front(), eager_seen.back());
}

TEST(Rollout, APopulationGivesEveryEpisodeANewPersonAndTheReportShowsWho) {
  const std::string dir = test::temp_dir();
  const test::CliResult r = test::run_cli(
      "rollout --policy " + test::tiny_policy("mini-chair", PolicyType::kDit).string() +
      " --population new-outside --episodes 3 --seed 40 --time-limit 2 --t-exec 8 --report " + dir +
      "/people");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("inside the range of demonstrators: 0 of 0 completed; outside: 0 of 3"),
            std::string::npos)
      << r.output;
  const sim::Population population = sim::population_by_name("new-outside");
  const CsvRecords csv = read_csv_records(
      dir + "/people/people.csv",
      {"episode", "seed", "person", "hand_height", "reach", "speed", "work_low", "work_high",
       "pause_low", "pause_high", "handover_offset", "left_handed", "inside_training_range",
       "progress", "success", "mistakes", "failures", "handover_collisions", "false_commitments"});
  ASSERT_EQ(csv.rows.size(), 3U);
  for (std::size_t i = 0; i < 3; ++i) {
    const sim::CollaboratorProfile p = population.person(static_cast<int>(i), 40);
    EXPECT_EQ(csv.text(i, 2), p.name);
    EXPECT_EQ(csv.number(i, 3), p.hand_height);  // written round-trip exact
    EXPECT_EQ(csv.number(i, 5), p.speed);
    EXPECT_EQ(csv.number(i, 7), p.work.high);
    EXPECT_EQ(csv.integer(i, 11), p.left_handed ? 1 : 0);
    EXPECT_EQ(csv.integer(i, 12), 0);  // nobody from new-outside is inside the training range
    EXPECT_EQ(sim::profile_json(read_person_cells(csv, i, 2)), sim::profile_json(p));
    EXPECT_EQ(csv.unsigned_integer(i, 1), 40 + i);
  }
  const std::string svg = test::read_text(dir + "/people/people.svg");
  std::size_t points = 0;
  for (std::size_t at = svg.find("class=\"point\""); at != std::string::npos;
       at = svg.find("class=\"point\"", at + 1))
    ++points;
  EXPECT_EQ(points, 3U);
  EXPECT_NE(svg.find("training range (demonstrators)"), std::string::npos);

  const test::CliResult bad = test::run_cli(
      "rollout --policy " + test::tiny_policy("mini-chair", PolicyType::kDit).string() +
      " --population new-outside --profile train-1 --episodes 1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("excludes"), std::string::npos) << bad.output;
}

}  // namespace
}  // namespace tandem
