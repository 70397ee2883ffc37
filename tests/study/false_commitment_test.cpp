// The false-commitment study at a tiny size: every file, the tables' numbers, determinism across
// jobs and shards, and bad input.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <regex>

#include "oracle.hpp"
#include "study/paired_drift.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/study/false_commitment_study.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"
#include "tandem/study/transitions_study.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

// a tiny DiT that reads the keys the simulator has, and one basin at Mini-Chair's wait pose
FalseCommitmentConfig tiny_study() {
  FalseCommitmentConfig c;
  c.policy = test::tiny_policy("mini-chair", PolicyType::kDit);
  c.basins = test::tiny_basins();
  c.t_exec = {4, 8};
  c.conditions = {"speed", "speed+steer+pull"};
  c.trials = 2;
  c.duration_s = 3.0;
  c.particles = 4;
  c.jobs = 2;
  return c;
}

TEST(FalseCommitmentStudy, WritesEveryFileWithTablesThatMatchTheTrials) {
  const FalseCommitmentConfig c = tiny_study();
  int calls = 0;
  const auto trials = run_false_commitment_study(c, [&](int done, int total) {
    ++calls;
    EXPECT_EQ(total, 8);
    EXPECT_LE(done, total);
  });
  ASSERT_EQ(trials.size(), 8U);
  EXPECT_EQ(calls, 8);
  const fs::path out = test::temp_dir();
  write_false_commitment_report(out, trials);
  for (const char* f :
       {"trials.csv", "summary.md", "drift.svg", "false_commitments.svg", "index.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;

  // trials.csv reads back exactly, in the grid's order with paired seeds
  const auto back = read_trials_csv(out / "trials.csv");
  ASSERT_EQ(back.size(), 8U);
  EXPECT_EQ(
      test::read_text(out / "trials.csv").substr(0, test::read_text(out / "trials.csv").find('\n')),
      "condition,t_exec,trial,seed,drift_m,false_commitments,false_starts");
  EXPECT_EQ(back[0].condition, "speed");
  EXPECT_EQ(back[7].condition, "speed+steer+pull");
  EXPECT_EQ(back[3].t_exec, 8);
  EXPECT_EQ(back[3].seed, 1U);
  for (const auto& r : back) EXPECT_GT(r.drift_m, 0.0);  // the robot moves in every trial

  // the Markdown drift table holds mean (SD) of each cell's rows
  const std::string md = test::read_text(out / "summary.md");
  EXPECT_NE(md.find("| T_a | speed | speed+steer+pull |"), std::string::npos) << md;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(md, m, std::regex(R"(\| 8 \| ([0-9.]+) \(([0-9.]+)\) \|)"))) << md;
  const double a = back[2].drift_m, b = back[3].drift_m;  // speed, T_a 8, trials 0 and 1
  EXPECT_NEAR(std::stod(m[1].str()), (a + b) / 2, 5e-4);
  EXPECT_NEAR(std::stod(m[2].str()), std::abs(a - b) / std::sqrt(2.0), 5e-4);
  EXPECT_NE(md.find("## False commitments"), std::string::npos);

  const std::string html = test::read_text(out / "index.html");
  for (const char* id : {"plot-drift", "plot-false-commitments", "<table>", "trials.csv"})
    EXPECT_NE(html.find(id), std::string::npos) << id;
  const std::string svg = test::read_text(out / "drift.svg");
  EXPECT_EQ(std::count(svg.begin(), svg.end(), '\n') > 10, true);
  std::ptrdiff_t bars = 0;
  for (std::size_t at = svg.find("class=\"bar\""); at != std::string::npos;
       at = svg.find("class=\"bar\"", at + 1))
    ++bars;
  EXPECT_EQ(bars, 4);  // 2 T_a x 2 conditions
}

TEST(FalseCommitmentStudy, SteeringAndThePullLowerTheDriftOfATrainedPolicy) {
  // the tiny DiT wanders at the waiting pose; FK steering toward the basin there and the pull
  // must cut its drift on the same seeded idle trials, by a margin
  FalseCommitmentConfig c = tiny_study();
  c.t_exec = {8};
  c.trials = 3;
  c.duration_s = 6.0;
  c.particles = 8;
  // measured 0.52 m against 0.11 m (2026-12-18)
  test::expect_paired_drift_halved(
      run_false_commitment_study(c),
      [](const IdleTrialResult& r) { return r.condition == "speed"; }, 3);
}

TEST(FalseCommitmentStudy, ShardsMergeIntoTheSameFilesAsOneRun) {
  FalseCommitmentConfig c = tiny_study();
  c.conditions = {"speed", "speed+pull"};
  c.t_exec = {4};
  const fs::path whole = test::temp_dir();
  write_false_commitment_report(whole, run_false_commitment_study(c));
  c.jobs = 1;
  c.shard.count = 3;
  std::vector<IdleTrialResult> merged;
  for (int i = 0; i < 3; ++i) {
    c.shard.index = i;
    const auto part = run_false_commitment_study(c);
    merged.insert(merged.begin(), part.begin(), part.end());  // out of order on purpose
  }
  const fs::path out = test::temp_dir();
  write_false_commitment_report(out, merged);
  for (const char* f : {"trials.csv", "summary.md", "drift.svg", "index.html"})
    EXPECT_EQ(test::read_text(out / f), test::read_text(whole / f)) << f;
}

TEST(FalseCommitmentStudy, TheCliRunsShardsAndMergesThem) {
  const FalseCommitmentConfig c = tiny_study();
  const std::string common = "study false-commitments --policy " + c.policy.string() +
                             " --basins " + c.basins.string() +
                             " --trials 1 --duration 2 --t-exec 4,8 --conditions speed,speed+pull";
  const fs::path dir = test::temp_dir();
  const auto whole = test::run_cli(common + " --out " + (dir / "whole").string());
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  EXPECT_NE(whole.output.find("| T_a | speed | speed+pull |"), std::string::npos) << whole.output;
  EXPECT_NE(whole.output.find("report: " + (dir / "whole" / "index.html").string()),
            std::string::npos);
  for (int i = 0; i < 2; ++i) {
    const auto part = test::run_cli(common + fmt::format(" --shard {}/2 --out ", i) +
                                    (dir / fmt::format("s{}", i)).string());
    ASSERT_EQ(part.exit_code, 0) << part.output;
  }
  const auto merged = test::run_cli("study merge --out " + (dir / "merged").string() + " " +
                                    (dir / "s0").string() + " " + (dir / "s1").string());
  ASSERT_EQ(merged.exit_code, 0) << merged.output;
  EXPECT_EQ(test::read_text(dir / "merged" / "trials.csv"),
            test::read_text(dir / "whole" / "trials.csv"));
  const auto bad = test::run_cli(common + " --shard 2/2 --out " + (dir / "x").string());
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("--shard 2/2"), std::string::npos) << bad.output;
}

TEST(FalseCommitmentStudy, APopulationGivesTrialKPersonKInEveryCell) {
  EXPECT_EQ(trial_person("train-2", "", 3, 7).name, "train-2");
  const sim::Population outside = sim::population_by_name("new-outside");
  EXPECT_EQ(sim::profile_json(trial_person("train-2", "new-outside", 3, 7)),
            sim::profile_json(outside.person(3, 7)));
  EXPECT_THROW((void)trial_person("train-2", "nobody", 0, 0), ConfigError);
  const fs::path dir = test::temp_dir();
  const FalseCommitmentConfig c = tiny_study();
  const auto r = test::run_cli("study false-commitments --policy " + c.policy.string() +
                               " --trials 1 --duration 1 --t-exec 4 --conditions speed "
                               "--population new-outside --out " +
                               (dir / "people").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(test::read_text(dir / "people" / "study.json").find("new-outside"), std::string::npos);
  const auto both =
      test::run_cli("study false-commitments --policy " + c.policy.string() +
                    " --population new-outside --profile train-1 --out " + (dir / "x").string());
  EXPECT_NE(both.exit_code, 0);
  EXPECT_NE(both.output.find("excludes"), std::string::npos) << both.output;
}

TEST(FalseCommitmentStudy, LatencyDelaysEveryChunkAndMustNotBeNegative) {
  FalseCommitmentConfig c = tiny_study();
  c.conditions = {"speed"};
  c.t_exec = {4};
  c.trials = 1;
  const std::vector<IdleTrialResult> prompt = run_false_commitment_study(c);
  c.latency_ms = 150.0;  // async: the robot keeps executing the old chunk meanwhile
  const std::vector<IdleTrialResult> late = run_false_commitment_study(c);
  ASSERT_EQ(late.size(), 1U);
  EXPECT_EQ(late[0].seed, prompt[0].seed);
  EXPECT_NE(late[0].drift_m, prompt[0].drift_m);
  // and it is the 150 ms trial: the transitions study's alignment cell, which sets the latency
  // per trial instead of per run, drifts exactly as far on the same seed and person
  TransitionsConfig t;
  t.policy = c.policy;
  t.strategies = {"align"};
  t.latency_ms = {150.0};
  t.idle_trials = 1;
  t.task_trials = 0;
  t.duration_s = c.duration_s;
  t.t_exec = 4;
  const std::vector<TransitionTrialResult> same = run_transitions_study(t);
  ASSERT_EQ(same.size(), 1U);
  EXPECT_EQ(same[0].drift_m, late[0].drift_m);
  c.latency_ms = -1.0;
  EXPECT_THROW(c.validate(), ConfigError);
}

TEST(FalseCommitmentStudy, BadInputIsRefusedWithTheFieldOrLine) {
  FalseCommitmentConfig c = tiny_study();
  c.conditions = {"speed", "steer"};
  EXPECT_THROW(c.validate(), ConfigError);
  c = tiny_study();
  c.shard = {2, 2};
  EXPECT_THROW(c.validate(), ConfigError);
  // a served policy steers on its server: a steered condition over one is refused before any
  // connection is tried
  c = tiny_study();
  c.policy = "ws://127.0.0.1:1";
  c.conditions = {"speed+steer+pull"};
  try {
    (void)run_false_commitment_study(c);
    FAIL() << "a steered condition over a server was run";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("steered by its server"), std::string::npos) << e.what();
  }
  const fs::path dir = test::temp_dir();
  std::ofstream(dir / "trials.csv") << trials_csv_header() << "\nspeed,4,0,0,0.5,0,0\nspeed,4,x\n";
  try {
    (void)read_trials_csv(dir / "trials.csv");
    FAIL() << "a malformed line was read";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("trials.csv:3"), std::string::npos) << e.what();
  }
}

TEST(SvgPlot, BarHeightsAreProportionalOnARoundAxis) {
  // the axis tops at 0.5 (the next 1-2-5 number above 0.3 + 0.1); bar heights in a 262 px plot
  const std::string svg =
      grouped_bar_svg("p", "t", "y", {"a", "b"}, {{"s", {0.3, 0.1}, {0.1, 0.0}}});
  EXPECT_NE(svg.find(R"(>0.5</text>)"), std::string::npos) << svg;
  EXPECT_NE(svg.find(R"(height="157.2")"), std::string::npos) << svg;  // 262 * 0.3 / 0.5
  EXPECT_NE(svg.find(R"(height="52.4")"), std::string::npos) << svg;   // 262 * 0.1 / 0.5
  EXPECT_THROW((void)grouped_bar_svg("p", "t", "y", {"a"}, {{"s", {1.0, 2.0}, {}}}), ConfigError);
}

}  // namespace
}  // namespace tandem
