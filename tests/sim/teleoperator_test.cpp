// The scripted teleoperator against the simulated person: success rates per profile, and the
// idle trial.

#include "tandem/sim/teleoperator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "tandem/metrics/path.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/sim/recorder.hpp"

namespace tandem::sim {
namespace {

// episodes with `person(e)`; counts the completed ones, expecting no false commitment or failure
int successes(const std::string& task, const std::function<CollaboratorProfile(int)>& person,
              int episodes) {
  EnvOptions options;
  options.task = task;
  Env env(options);
  int ok = 0;
  for (int e = 0; e < episodes; ++e) {
    const std::uint64_t seed = 100 + static_cast<std::uint64_t>(e);
    const CollaboratorProfile profile = person(e);
    const EpisodeRecord r = record_episode(env, seed, teleoperator_driver(env, seed + 1), nullptr,
                                           {}, {.profile = profile, .idle = {}});
    ok += r.success ? 1 : 0;
    if (!r.success)
      std::cout << "not completed: " << profile_json(profile) << " seed " << seed << "\n";
    EXPECT_EQ(env.stats().false_commitments, 0) << profile.name << " seed " << seed;
    EXPECT_EQ(env.stats().failures, 0) << profile.name << " seed " << seed;
  }
  return ok;
}

int successes(const std::string& task, const CollaboratorProfile& profile, int episodes) {
  return successes(
      task, [&profile](int) { return profile; }, episodes);
}

// every person a built-in population draws, inside and outside the training range
void expect_population_served(const std::string& task, int episodes, int allowed_failures) {
  for (const Population& population : builtin_populations()) {
    const int ok = successes(
        task, [&population](int e) { return population.person(e, 21); }, episodes);
    EXPECT_GE(ok, episodes - allowed_failures) << population.name;
  }
}

TEST(Teleoperator, CompletesMiniChairWithEveryTrainingProfile) {
  for (const CollaboratorProfile& p : training_profiles()) {
    EXPECT_GE(successes("mini-chair", p, 20), 19) << p.name;  // >= 95 %
  }
}

TEST(Teleoperator, CompletesMiniChairWithHeldOutProfiles) {
  for (const CollaboratorProfile& p : held_out_profiles()) {
    EXPECT_GE(successes("mini-chair", p, 20), 18) << p.name;  // >= 90 %
  }
}

TEST(Teleoperator, CompletesAbstractAssemblyWithEveryTrainingProfile) {
  for (const CollaboratorProfile& p : training_profiles()) {
    EXPECT_GE(successes("abstract-assembly", p, 20), 19) << p.name;
  }
}

TEST(Teleoperator, CompletesAbstractAssemblyWithHeldOutProfiles) {
  for (const CollaboratorProfile& p : held_out_profiles()) {
    EXPECT_GE(successes("abstract-assembly", p, 20), 18) << p.name;
  }
}

TEST(Teleoperator, CompletesRadioWithEveryTrainingProfile) {
  for (const CollaboratorProfile& p : training_profiles()) {
    EXPECT_GE(successes("radio", p, 20), 19) << p.name;
  }
}

TEST(Teleoperator, CompletesRadioWithHeldOutProfiles) {
  for (const CollaboratorProfile& p : held_out_profiles()) {
    EXPECT_GE(successes("radio", p, 20), 18) << p.name;
  }
}

TEST(Teleoperator, CompletesMiniChairWithPopulationDraws) {
  expect_population_served("mini-chair", 10, 1);
}

TEST(Teleoperator, CompletesAbstractAssemblyWithPopulationDraws) {
  expect_population_served("abstract-assembly", 10, 1);
}

TEST(Teleoperator, CompletesRadioWithPopulationDraws) { expect_population_served("radio", 4, 0); }

// A Mini-Chair recovery demo recorded with the miss chance `chance` at 1 (and no scripted
// first-grasp miss), the number of its steps of `kind`, and for each grasp-miss event the frame
// just before the gripper reopened, where the fingers must have closed on nothing.
struct RecoveryDemo {
  EpisodeRecord record;
  int steps = 0;
  std::vector<Eigen::Index> miss_frames;
  Eigen::Vector3d wait_pose;
};

RecoveryDemo record_recovery(double TeleoperatorConfig::*chance, TaskStep::Kind kind) {
  EnvOptions options;
  options.task = "mini-chair";
  Env env(options);
  TeleoperatorConfig config;
  config.miss_probability = 0.0;
  config.*chance = 1.0;
  RecoveryDemo demo{record_episode(env, 7, teleoperator_driver(env, 8, config)),
                    0,
                    {},
                    env.task().layout().wait_pose};
  for (const TaskStep& s : env.task_steps()) demo.steps += s.kind == kind ? 1 : 0;
  const std::vector<double>& t = demo.record.timestamps;
  for (const auto& e : nlohmann::json::parse(demo.record.events_json)) {
    if (e["kind"] != "grasp-miss") continue;
    const auto at = std::lower_bound(t.begin(), t.end(), e["t"].get<double>() - 1e-9);
    demo.miss_frames.push_back(std::max<Eigen::Index>(0, (at - t.begin()) - 1));
    EXPECT_LT(demo.record.obs.at("gripper")(demo.miss_frames.back(), 0), 0.05)
        << "the fingers met something at the miss at " << e["t"];
  }
  return demo;
}

TEST(Teleoperator, RecoversFromMissesNoticedOnlyAtTheWaitingPose) {
  // recovery demos: every pick of an item to hand over misses, unnoticed until the empty gripper
  // reaches the waiting pose, then it goes back for the item and the task still completes
  const RecoveryDemo demo =
      record_recovery(&TeleoperatorConfig::unnoticed_miss_probability, TaskStep::Kind::kDeliver);
  ASSERT_TRUE(demo.record.success);
  ASSERT_GE(demo.steps, 2);
  const FrameMatrix& tcp = demo.record.obs.at("eef_pos");
  for (const Eigen::Index i : demo.miss_frames) {
    EXPECT_LT((tcp.row(i).transpose().cast<double>() - demo.wait_pose).norm(), 0.03)
        << "not at the waiting pose at frame " << i;
  }
  // each delivery's first pick, and no regrasp misses
  EXPECT_EQ(static_cast<int>(demo.miss_frames.size()), demo.steps);
}

TEST(Teleoperator, RecoversFromTakeBacksThatCloseOnNothing) {
  // recovery demos: every take-back's first grasp closes above and beside the tool the person
  // holds out; the teleoperator sees the empty fingers, grasps again and the task completes
  const RecoveryDemo demo =
      record_recovery(&TeleoperatorConfig::takeback_miss_probability, TaskStep::Kind::kTakeBack);
  ASSERT_TRUE(demo.record.success);
  ASSERT_EQ(demo.steps, 2);
  const EpisodeRecord& r = demo.record;
  const FrameMatrix& tcp = r.obs.at("eef_pos");
  const FrameMatrix& left = r.obs.at("hand_left_pos");
  const FrameMatrix& right = r.obs.at("hand_right_pos");
  const FrameMatrix& seat = r.obs.at("seat_screwdriver_pos");
  const FrameMatrix& back = r.obs.at("back_screwdriver_pos");
  for (const Eigen::Index i : demo.miss_frames) {
    // 3.5 cm above a tool in the person's hand
    const auto p = tcp.row(i);
    const FrameMatrix& tool = (seat.row(i) - p).norm() < (back.row(i) - p).norm() ? seat : back;
    EXPECT_NEAR(p(2) - tool(i, 2), 0.035, 0.01) << "frame " << i;
    EXPECT_LE(std::abs(p(1) - tool(i, 1)), 0.02) << "frame " << i;
    EXPECT_LT(std::min((left.row(i) - tool.row(i)).norm(), (right.row(i) - tool.row(i)).norm()),
              0.1f)
        << "the tool is not in the person's hand at frame " << i;
  }
  // each take-back's first grasp, and no miss on the retry
  EXPECT_EQ(static_cast<int>(demo.miss_frames.size()), demo.steps);
}

TEST(Teleoperator, RadioHasTheHandOversAndStepsOfThePaper) {
  // 2 tool hand-overs (R2H and H2R), 8 object hand-overs, 2 sequential robot steps
  EnvOptions options;
  options.task = "radio";
  Env env(options);
  const EpisodeRecord r = record_episode(env, 1, teleoperator_driver(env, 2));
  ASSERT_TRUE(r.success);
  int deliveries = 0;
  int placements = 0;
  int take_backs = 0;
  for (const TaskStep& s : env.task_steps()) {
    deliveries += s.kind == TaskStep::Kind::kDeliver ? 1 : 0;
    placements += s.kind == TaskStep::Kind::kPlace ? 1 : 0;
    take_backs += s.kind == TaskStep::Kind::kTakeBack ? 1 : 0;
  }
  EXPECT_EQ(deliveries, 9);  // the screwdriver and 8 parts
  EXPECT_EQ(placements, 2);
  EXPECT_EQ(take_backs, 1);
  int handovers = 0;
  for (const auto& e : nlohmann::json::parse(r.events_json))
    handovers += e["kind"] == "handover" ? 1 : 0;
  EXPECT_EQ(handovers, 9);  // robot-to-person; the person-to-robot one ends in the tray
}

TEST(Teleoperator, AnswersPurpleWithBothColours) {
  // the multimodal step: over episodes, a purple block is matched with red and with blue
  EnvOptions options;
  options.task = "abstract-assembly";
  Env env(options);
  std::set<std::string> answers;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    const EpisodeRecord r = record_episode(env, seed, teleoperator_driver(env, seed + 1));
    const std::vector<std::string> colours = [&] {
      std::vector<std::string> c;
      std::stringstream words(env.ground_truth().intent);
      for (std::string w; words >> w;) c.push_back(w);
      return c;
    }();
    int slot = 0;
    for (const auto& e : nlohmann::json::parse(r.events_json)) {
      if (e["kind"] != "step-done") continue;
      if (colours[static_cast<std::size_t>(slot)] == "purple") {
        answers.insert(e["object"].get<std::string>().find("red") != std::string::npos ? "red"
                                                                                       : "blue");
      }
      ++slot;
    }
  }
  EXPECT_EQ(answers, (std::set<std::string>{"blue", "red"}));
}

TEST(Teleoperator, IdleTrialNeverCommitsAndBarelyDrifts) {
  EnvOptions options;
  options.idle = true;
  options.profile = held_out_profiles().front();
  Env env(options);
  const EpisodeRecord r = record_episode(env, 3, teleoperator_driver(env, 4));
  EXPECT_NEAR(r.timestamps.back(), 300.0, 0.06);  // 5 simulated minutes
  EXPECT_EQ(env.stats().false_commitments, 0);
  EXPECT_EQ(env.stats().false_starts, 0);
  const FrameMatrix& p = r.obs.at("eef_pos");
  EXPECT_LT(path_length(p.cast<double>()), 0.01);
}

TEST(Teleoperator, SometimesRecoversFromAMissedGrasp) {
  EnvOptions options;
  Env env(options);
  int misses = 0;
  int recovered = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    const EpisodeRecord r = record_episode(env, seed, teleoperator_driver(env, seed + 1));
    if (env.stats().mistakes > 0) {
      ++misses;
      recovered += r.success ? 1 : 0;
    }
  }
  EXPECT_GE(misses, 1);  // 20 % per episode: P(no miss in 20) = 1 %
  EXPECT_EQ(recovered, misses);
}

}  // namespace
}  // namespace tandem::sim
