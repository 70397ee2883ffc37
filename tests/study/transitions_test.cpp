// The chunk-transition study at a tiny size: every file, the table's numbers, what each strategy
// does differently in closed loop, shards, and bad input; and the direction of steering.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <regex>

#include "oracle.hpp"
#include "study/paired_drift.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/study/transitions_study.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

TransitionsConfig tiny_study() {
  TransitionsConfig c;
  c.policy = test::tiny_policy("mini-chair", PolicyType::kDit);
  c.basins = test::tiny_basins();
  c.strategies = {"align", "ensemble", "aggregate", "rtc", "rtc+steer+pull", "bid", "roll-forward"};
  c.latency_ms = {0, 200};
  c.idle_trials = 1;
  c.duration_s = 3.0;
  c.task_trials = 1;
  c.task_time_limit_s = 3.0;
  c.particles = 4;
  c.jobs = 2;
  return c;
}

const TransitionTrialResult& find(const std::vector<TransitionTrialResult>& rows,
                                  const std::string& kind, const std::string& strategy,
                                  double latency) {
  for (const auto& r : rows) {
    if (r.kind == kind && r.strategy == strategy && r.latency_ms == latency) return r;
  }
  throw std::runtime_error("no such trial");
}

TEST(TransitionsStudy, WritesEveryFileAndEachStrategyJoinsChunksItsOwnWay) {
  TransitionsConfig c = tiny_study();
  const auto trials = run_transitions_study(c);
  ASSERT_EQ(trials.size(), 28U);  // (idle + task) x 7 strategies x 2 latencies
  const fs::path out = test::temp_dir();
  write_transitions_report(out, trials);
  for (const char* f : {"trials.csv", "summary.md", "index.html", "false_commitments.svg",
                        "drift.svg", "idle_jerk.svg", "task_time.svg", "task_jerk.svg"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const auto back = read_transition_trials(out / "trials.csv");
  ASSERT_EQ(back.size(), trials.size());
  EXPECT_EQ(back.front().kind, "idle");
  EXPECT_EQ(back.back().kind, "task");
  for (const auto& r : back) {
    EXPECT_EQ(r.seed, 0U);  // paired: trial 0 of every cell
    EXPECT_GT(r.chunks, 0);
    EXPECT_GT(r.jerk, 0.0) << r.strategy;
  }
  // 3 s at 15 Hz = 45 steps: ACT queries at every step, alignment every T_a = 8; with 200 ms
  // (3 steps) of latency one request is in flight at a time, so ACT asks every 4th step
  const auto chunks = [&](const char* s, double l) { return find(back, "idle", s, l).chunks; };
  EXPECT_GE(chunks("ensemble", 0), 40);
  EXPECT_LE(chunks("align", 0), 7);
  EXPECT_NEAR(chunks("ensemble", 200), 45 / 4.0, 2.0);
  // RTC asks every T_a steps whatever the latency
  EXPECT_NEAR(chunks("rtc", 200), 45 / 8.0, 1.5);

  const std::string md = test::read_text(out / "summary.md");
  EXPECT_NE(md.find("| strategy | 0 ms | 200 ms |"), std::string::npos) << md;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(
      md, m,
      std::regex(
          R"(## Idle trials: waiting drift \(m\)\n\n[^\n]*\n[^\n]*\n\| align \| ([0-9.]+) \(0\.000\) \|)")))
      << md;
  EXPECT_NEAR(std::stod(m[1].str()), find(back, "idle", "align", 0).drift_m, 5e-4);
  EXPECT_NE(md.find("| rtc+steer+pull | 0 of 1 | 0 of 1 |"), std::string::npos) << md;
  const std::string svg = test::read_text(out / "false_commitments.svg");
  std::ptrdiff_t bars = 0;
  for (auto at = svg.find("class=\"bar\""); at != std::string::npos;
       at = svg.find("class=\"bar\"", at + 1))
    ++bars;
  EXPECT_EQ(bars, 14);
  const std::string html = test::read_text(out / "index.html");
  for (const char* id : {"plot-false_commitments", "plot-task_time", "<table>"})
    EXPECT_NE(html.find(id), std::string::npos) << id;
}

TEST(TransitionsStudy, TheBasinCriterionAndThePullLowerBidsDrift) {
  // BID alone lets the tiny DiT wander at the waiting pose; the basin reward as BID's third
  // criterion and the pull must cut its drift on the same seeded idle trials, by a margin
  TransitionsConfig c = tiny_study();
  c.strategies = {"bid", "bid+steer+pull"};
  c.latency_ms = {0};
  c.idle_trials = 3;
  c.duration_s = 6.0;
  c.task_trials = 0;
  // measured 0.48 / 0.53 / 0.48 m against 0.07 m each (2026-12-18)
  test::expect_paired_drift_halved(
      run_transitions_study(c), [](const TransitionTrialResult& r) { return r.strategy == "bid"; },
      3);
}

TEST(TransitionsStudy, TheCliRunsShardsAndMergesThem) {
  const TransitionsConfig c = tiny_study();
  const std::string common = "study transitions --policy " + c.policy.string() +
                             " --strategies align,rtc,ensemble --latency-ms 0,100 "
                             "--idle-trials 1 --task-trials 0 --duration 2";
  const fs::path dir = test::temp_dir();
  const auto whole = test::run_cli(common + " --out " + (dir / "whole").string());
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  EXPECT_NE(whole.output.find("| strategy | 0 ms | 100 ms |"), std::string::npos) << whole.output;
  for (int i = 0; i < 2; ++i) {
    const auto part = test::run_cli(common + fmt::format(" --shard {}/2 --out ", i) +
                                    (dir / fmt::format("s{}", i)).string());
    ASSERT_EQ(part.exit_code, 0) << part.output;
  }
  const auto merged = test::run_cli("study merge --out " + (dir / "merged").string() + " " +
                                    (dir / "s0").string() + " " + (dir / "s1").string());
  ASSERT_EQ(merged.exit_code, 0) << merged.output;
  for (const char* f : {"trials.csv", "summary.md", "drift.svg"})
    EXPECT_EQ(test::read_text(dir / "merged" / f), test::read_text(dir / "whole" / f)) << f;
}

TEST(TransitionsStudy, BadInputIsRefusedWithTheFieldOrLine) {
  const auto refused = [](TransitionsConfig c, const std::string& what) {
    try {
      c.validate();
      ADD_FAILURE() << "accepted; expected " << what;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  TransitionsConfig c = tiny_study();
  c.strategies = {"align", "smooth"};
  refused(c, "one of align, plain, ensemble");
  c = tiny_study();
  c.basins.clear();
  refused(c, "needs --basins");
  c = tiny_study();
  c.latency_ms = {0, -5};
  refused(c, "--latency-ms must be >= 0");
  c = tiny_study();
  c.idle_trials = 0;
  c.task_trials = 0;
  refused(c, "both 0");
  // strategies that sample against the executor's plan cannot run on a served policy
  c = tiny_study();
  c.policy = "ws://127.0.0.1:1";
  c.strategies = {"bid"};
  try {
    (void)run_transitions_study(c);
    ADD_FAILURE() << "BID over a server was run";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("with a local policy"), std::string::npos) << e.what();
  }
  // tandem rollout / run take the same names
  const auto unknown = test::run_cli("rollout --policy " + tiny_study().policy.string() +
                                     " --transition wobble --episodes 1");
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_NE(unknown.output.find("unknown chunk-transition strategy \"wobble\""), std::string::npos)
      << unknown.output;
  const auto served = test::run_cli("rollout --remote ws://127.0.0.1:1 --transition bid");
  EXPECT_NE(served.exit_code, 0);
  EXPECT_NE(served.output.find("it needs --policy"), std::string::npos) << served.output;
  const fs::path dir = test::temp_dir();
  {
    std::ofstream f(dir / "trials.csv");
    f << "kind,strategy,latency_ms,trial,seed,drift_m,false_commitments,false_starts,jerk,"
         "completed,time_s,failures,handover_collisions,chunks\n"
         "idle,align,0,0,0,0.1,0,0,1,0,3,0,0,2\n"
         "idle,wobble,0,0,0,0.1,0,0,1,0,3,0,0,2\n";
  }
  try {
    (void)read_transition_trials(dir / "trials.csv");
    ADD_FAILURE() << "an unknown strategy was read";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("trials.csv:3: column 'strategy'"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace tandem
