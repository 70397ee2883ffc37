// The jerk, models-speed, data-budget and user studies at a tiny size: every file, tables that
// parse and agree with the per-trial CSV (numpy and scipy as references), and bad input.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <sstream>

#include "oracle.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/metrics/jerk.hpp"
#include "tandem/sim/profile.hpp"
#include "tandem/study/data_budget_study.hpp"
#include "tandem/study/jerk_study.hpp"
#include "tandem/study/models_speed_study.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"
#include "tandem/study/user_study.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

// the cells of the Markdown table row that starts with `first` ("| first | a | b |")
std::vector<std::string> markdown_row(const std::string& md, const std::string& first) {
  const std::size_t at = md.find("| " + first + " |");
  if (at == std::string::npos) return {};
  const std::string line = md.substr(at, md.find('\n', at) - at);
  std::vector<std::string> cells;
  std::stringstream s(line.substr(1));
  for (std::string cell; std::getline(s, cell, '|');) {
    const std::size_t b = cell.find_first_not_of(' '), e = cell.find_last_not_of(' ');
    if (b != std::string::npos) cells.push_back(cell.substr(b, e - b + 1));
  }
  return cells;
}

// "mean (sd)" -> {mean, sd}
std::pair<double, double> parse_mean_sd(const std::string& cell) {
  std::smatch m;
  EXPECT_TRUE(std::regex_match(cell, m, std::regex(R"(([-0-9.]+) \(([0-9.]+)\))"))) << cell;
  return {std::stod(m[1].str()), std::stod(m[2].str())};
}

TEST(StudyConditions, NamesParseIntoSpeedSteerAndPull) {
  const StudyCondition base = parse_condition("base", 1.5);
  EXPECT_EQ(base.speed, 1.0);
  EXPECT_FALSE(base.steered());
  const StudyCondition all = parse_condition("speed+steer+pull", 1.5);
  EXPECT_EQ(all.speed, 1.5);
  EXPECT_TRUE(all.steer && all.pull);
  const StudyCondition pull = parse_condition("speed+pull", 2.0);
  EXPECT_TRUE(pull.pull && !pull.steer);
  EXPECT_EQ(pull.speed, 2.0);
  for (const char* bad : {"steer", "speed+pull+steer", "speed+", "fast"})
    EXPECT_THROW((void)parse_condition(bad, 1.5), ConfigError) << bad;
}

TEST(StudyParticipants, AreDrawnBetweenTheHeldOutPeopleAndDifferByIndex) {
  const auto& a = sim::held_out_profiles()[0];
  const auto& b = sim::held_out_profiles()[1];
  const auto within = [](double v, double x, double y) {
    return v >= std::min(x, y) && v <= std::max(x, y);
  };
  for (int i = 0; i < 16; ++i) {
    const sim::CollaboratorProfile p = sim::draw_participant(i, 7);
    EXPECT_EQ(p.name, fmt::format("participant-{}", i));
    EXPECT_TRUE(within(p.hand_height, a.hand_height, b.hand_height));
    EXPECT_TRUE(within(p.speed, a.speed, b.speed));
    EXPECT_TRUE(within(p.work.low, a.work.low, b.work.low));
    EXPECT_TRUE(within(p.pause.high, a.pause.high, b.pause.high));
    EXPECT_LE(p.work.low, p.work.high);
    EXPECT_EQ(p.speed, sim::draw_participant(i, 7).speed);  // seeded
  }
  EXPECT_NE(sim::draw_participant(0, 7).speed, sim::draw_participant(1, 7).speed);
  EXPECT_NE(sim::draw_participant(0, 7).speed, sim::draw_participant(0, 8).speed);
}

TEST(JerkStudy, WritesEveryFileAndItsTableIsNumpyOfTheSamples) {
  JerkStudyConfig c;
  c.policy = test::tiny_policy("mini-chair", PolicyType::kDit);
  c.t_exec = {4, 8};
  c.handovers = 2;
  c.duration_s = 3.0;
  c.jobs = 2;
  const std::vector<HandoverJerk> results = run_jerk_study(c);
  ASSERT_EQ(results.size(), 4U);
  for (const HandoverJerk& r : results) {
    EXPECT_NEAR(r.duration_s, 3.0, 0.05);
    // one sample per simulator step (20 Hz x speed 1.5, rounded to whole physics steps), less
    // the 6 edge samples
    ASSERT_GE(r.time.size(), 2U);
    const double dt = r.time[1] - r.time[0];
    EXPECT_NEAR(dt, 0.035, 1e-9);
    EXPECT_EQ(r.jerk.size(), static_cast<std::size_t>(std::lround(r.duration_s / dt)) - 6);
    // the executed commands: one per executor action, every 2 simulator steps
    ASSERT_GE(r.executed_time.size(), 2U);
    EXPECT_NEAR(r.executed_time[1] - r.executed_time[0], 2 * dt, 1e-9);
    EXPECT_EQ(r.executed_jerk.size(), r.executed_time.size());
    EXPECT_NEAR(static_cast<double>(r.executed_jerk.size()), r.duration_s / (2 * dt) - 6, 1.0);
  }
  EXPECT_EQ(results[2].t_exec, 8);
  EXPECT_EQ(results[3].seed, 1U);
  const fs::path out = test::temp_dir();
  write_jerk_report(out, results);
  for (const char* f : {"handovers.csv", "jerk.csv", "executed_jerk.csv", "summary.md",
                        "jerk_box.svg", "jerk_kde.svg", "executed_jerk_box.svg", "index.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const std::string md = test::read_text(out / "summary.md");
  const auto row = markdown_row(md, "4");
  ASSERT_EQ(row.size(), 8U) << md;
  std::vector<double> pooled;
  for (int k : {0, 1}) pooled.insert(pooled.end(), results[k].jerk.begin(), results[k].jerk.end());
  const nlohmann::json ref =
      test::run_oracle({{"op", "statistics"}, {"values", pooled}, {"q", {50.0, 90.0}}});
  EXPECT_EQ(std::stoul(row[3]), pooled.size());
  EXPECT_NEAR(std::stod(row[4]), ref["percentiles"][0].get<double>(), 1e-3);
  EXPECT_NEAR(std::stod(row[5]), ref["mean"].get<double>(), 1e-3);
  EXPECT_NEAR(std::stod(row[6]), ref["percentiles"][1].get<double>(), 1e-3);
  // the executed commands' table, against numpy likewise
  const std::string executed_md = md.substr(md.find("## Jerk of the executed commands"));
  const auto executed_row = markdown_row(executed_md, "4");
  ASSERT_EQ(executed_row.size(), 5U) << md;
  std::vector<double> commanded;
  for (int k : {0, 1})
    commanded.insert(commanded.end(), results[k].executed_jerk.begin(),
                     results[k].executed_jerk.end());
  const nlohmann::json executed_ref =
      test::run_oracle({{"op", "statistics"}, {"values", commanded}, {"q", {50.0, 90.0}}});
  EXPECT_EQ(std::stoul(executed_row[1]), commanded.size());
  EXPECT_NEAR(std::stod(executed_row[2]), executed_ref["percentiles"][0].get<double>(), 1e-3);
  EXPECT_NEAR(std::stod(executed_row[4]), executed_ref["percentiles"][1].get<double>(), 1e-3);
  const std::string csv = test::read_text(out / "jerk.csv");
  EXPECT_EQ(static_cast<std::size_t>(std::count(csv.begin(), csv.end(), '\n')),
            1 + pooled.size() + results[2].jerk.size() + results[3].jerk.size());
  const std::string box = test::read_text(out / "jerk_box.svg");
  std::size_t boxes = 0;
  for (auto at = box.find("class=\"box\""); at != std::string::npos;
       at = box.find("class=\"box\"", at + 1))
    ++boxes;
  EXPECT_EQ(boxes, 2U);
  EXPECT_NE(test::read_text(out / "jerk_kde.svg").find("class=\"line\""), std::string::npos);
  // without alignment the executor installs each chunk from its start: other commands
  JerkStudyConfig unaligned = c;
  unaligned.t_exec = {4};
  unaligned.handovers = 1;
  unaligned.align = false;
  const std::vector<HandoverJerk> raw = run_jerk_study(unaligned);
  ASSERT_EQ(raw.size(), 1U);
  EXPECT_EQ(raw[0].seed, results[0].seed);
  EXPECT_NE(raw[0].executed_jerk, results[0].executed_jerk);
  // with inference latency each chunk arrives 0.1 s after its request (async)
  unaligned.align = true;
  unaligned.latency_ms = 100.0;
  const std::vector<HandoverJerk> late = run_jerk_study(unaligned);
  EXPECT_NE(late[0].executed_jerk, results[0].executed_jerk);
  // and those are the jerk of the commands of the rollout without alignment and of the one with
  // 0.1 s of latency, each set on the trial itself
  const auto executed_jerk = [&](bool align, double latency_s) {
    TrialSpec t =
        task_trial(c.policy, "mini-chair", trial_person(c.profile, c.population, 0, c.seed),
                   c.duration_s, 4, parse_condition(c.condition, c.speed), c.particles, c.seed);
    t.stop_after_steps = 1;
    t.align = align;
    t.latency_s = latency_s;
    std::vector<double> out;
    run_trials({t}, {}, [&](std::size_t, const RolloutEpisode& e) {
      const Eigen::VectorXd m = jerk(e.executed_positions(), e.executed_times()).magnitude;
      out.assign(m.data(), m.data() + m.size());
    });
    return out;
  };
  EXPECT_EQ(raw[0].executed_jerk, executed_jerk(false, 0.0));
  EXPECT_EQ(late[0].executed_jerk, executed_jerk(true, 0.1));
  JerkStudyConfig bad = c;
  bad.handovers = 0;
  EXPECT_THROW((void)run_jerk_study(bad), ConfigError);
  bad = c;
  bad.latency_ms = -1.0;
  EXPECT_THROW(bad.validate(), ConfigError);
}

TEST(ModelsSpeedStudy, RunsEachPolicyOnItsOwnTaskAtBothRates) {
  ModelsSpeedConfig c;
  c.policies = {test::tiny_policy("mini-chair", PolicyType::kDit),
                test::tiny_policy("abstract-assembly", PolicyType::kFlow)};
  c.episodes = 2;
  c.duration_s = 2.0;
  c.jobs = 2;
  const std::vector<ModelRollout> rows = run_models_speed_study(c);
  ASSERT_EQ(rows.size(), 8U);
  EXPECT_EQ(rows[0].task, "mini-chair");
  EXPECT_EQ(rows[0].family, "dit");
  EXPECT_EQ(rows[2].condition, "speed");
  EXPECT_EQ(rows[4].task, "abstract-assembly");
  EXPECT_EQ(rows[4].family, "flow");
  for (const ModelRollout& r : rows) {
    EXPECT_NEAR(r.stats.duration, 2.0, 0.06);  // nothing completes a task in 2 s
    EXPECT_LE(r.stats.robot_active, r.stats.duration + 1e-9);
  }
  // "speed" executes the same chunks 1.5x as fast, so in the same 2 s each policy's arm covers
  // more of its path than at the base rate, on every paired seed (measured 1.30x for both)
  for (std::size_t p : {0U, 4U}) {
    double base = 0.0, fast = 0.0;
    for (std::size_t k = 0; k < 2; ++k) {
      EXPECT_GT(rows[p + 2 + k].stats.path_length, rows[p + k].stats.path_length)
          << rows[p].family << " seed " << k;
      base += rows[p + k].stats.path_length;
      fast += rows[p + 2 + k].stats.path_length;
    }
    EXPECT_GT(fast, 1.15 * base) << rows[p].family;
  }
  const fs::path out = test::temp_dir();
  write_models_speed_report(out, rows);
  for (const char* f : {"rollouts.csv", "summary.md", "time.svg", "progress.svg", "index.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const std::string md = test::read_text(out / "summary.md");
  const auto row = markdown_row(md, "abstract-assembly");
  ASSERT_EQ(row.size(), 12U) << md;
  EXPECT_EQ(row[1], "flow");
  EXPECT_EQ(row[2], "base");
  const auto [robot_mean, robot_sd] = parse_mean_sd(row[6]);
  const double r4 = rows[4].stats.robot_active, r5 = rows[5].stats.robot_active;
  EXPECT_NEAR(robot_mean, (r4 + r5) / 2, 0.051);
  EXPECT_NEAR(robot_sd, std::abs(r4 - r5) / std::sqrt(2.0), 0.051);
  ModelsSpeedConfig bad = c;
  bad.conditions = {"turbo"};
  EXPECT_THROW((void)run_models_speed_study(bad), ConfigError);
}

TEST(DataBudgetStudy, SplitsErrorsPerBudgetAndRefusesMixedTasks) {
  DataBudgetConfig c;
  c.policies = {test::tiny_policy("radio", PolicyType::kFlow, 2),
                test::tiny_policy("radio", PolicyType::kFlow, 3)};
  c.episodes = 2;
  c.duration_s = 2.0;
  c.jobs = 2;
  const std::vector<BudgetRollout> rows = run_data_budget_study(c);
  ASSERT_EQ(rows.size(), 4U);
  EXPECT_EQ(rows[0].demos, 2);
  EXPECT_EQ(rows[3].demos, 3);
  const fs::path out = test::temp_dir();
  write_data_budget_report(out, rows);
  for (const char* f : {"rollouts.csv", "summary.md", "errors.svg", "progress.svg", "index.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const std::string md = test::read_text(out / "summary.md");
  for (const char* budget : {"2", "3"}) {
    const auto row = markdown_row(md, budget);
    ASSERT_EQ(row.size(), 7U) << md;
    EXPECT_EQ(row[1], "2");
  }
  std::size_t bars = 0;
  const std::string svg = test::read_text(out / "errors.svg");
  for (auto at = svg.find("class=\"bar\""); at != std::string::npos;
       at = svg.find("class=\"bar\"", at + 1))
    ++bars;
  EXPECT_EQ(bars, 8U);  // 2 budgets x 4 kinds of error
  c.policies.push_back(test::tiny_policy("mini-chair", PolicyType::kFlow));
  try {
    (void)run_data_budget_study(c);
    FAIL() << "mixed tasks were accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("trained on mini-chair"), std::string::npos) << e.what();
  }
}

TEST(UserStudy, CounterbalancesTheOrderAndRunsBothConfigurations) {
  UserStudyConfig c;
  c.policy = test::tiny_policy("mini-chair", PolicyType::kDit);
  c.basins = test::tiny_basins();
  c.t_exec = {4, 8};
  c.participants = 2;
  c.duration_s = 2.0;
  c.particles = 4;
  c.jobs = 2;
  const std::vector<UserSession> sessions = run_user_study(c);
  ASSERT_EQ(sessions.size(), 4U);
  EXPECT_EQ(sessions[0].configuration, "T_a=4 speed");  // participant 0: A first
  EXPECT_EQ(sessions[1].configuration, "T_a=8 speed+steer+pull");
  EXPECT_EQ(sessions[2].configuration, "T_a=8 speed+steer+pull");  // participant 1: B first
  EXPECT_EQ(sessions[3].session, 1);
  EXPECT_EQ(sessions[0].profile, "participant-0");
  const fs::path out = test::temp_dir();
  write_user_study_report(out, sessions);
  for (const char* f : {"sessions.csv", "summary.md", "time.svg", "events.svg", "index.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_EQ(markdown_row(test::read_text(out / "summary.md"), "time on task (s)").size(), 6U);
  UserStudyConfig bad = c;
  bad.t_exec = {4};
  EXPECT_THROW(bad.validate(), ConfigError);
  bad = c;
  bad.participants = 1;
  EXPECT_THROW(bad.validate(), ConfigError);
}

TEST(UserStudy, TTestsInTheTableMatchScipyOnFixedSessions) {
  // 5 participants with fixed numbers for both configurations
  const double a_time[] = {310, 295, 330, 301, 322}, b_time[] = {280, 290, 300, 285, 310};
  const int a_fail[] = {2, 1, 3, 0, 2}, b_fail[] = {0, 1, 1, 0, 0};
  std::vector<UserSession> sessions;
  const auto session = [](int p, int s, const char* configuration, double time, int failures) {
    UserSession u{p, "x", s, configuration, 0, {}};
    u.stats.duration = time;
    u.stats.failures = failures;
    return u;
  };
  for (int p = 0; p < 5; ++p) {
    sessions.push_back(session(p, 0, "A", a_time[p], a_fail[p]));
    sessions.push_back(session(p, 1, "B", b_time[p], b_fail[p]));
  }
  const fs::path out = test::temp_dir();
  write_user_study_report(out, sessions);
  const std::string md = test::read_text(out / "summary.md");
  nlohmann::json pairs = nlohmann::json::array();
  pairs.push_back(
      {std::vector<double>(a_time, a_time + 5), std::vector<double>(b_time, b_time + 5)});
  pairs.push_back({std::vector<int>(a_fail, a_fail + 5), std::vector<int>(b_fail, b_fail + 5)});
  const nlohmann::json ref = test::run_oracle({{"op", "ttest_rel"}, {"pairs", pairs}});
  const auto time = markdown_row(md, "time on task (s)");
  const auto fail = markdown_row(md, "failures");
  ASSERT_EQ(time.size(), 6U) << md;
  ASSERT_EQ(fail.size(), 6U) << md;
  EXPECT_NEAR(std::stod(time[3]), ref["results"][0]["t"].get<double>(), 1e-3);
  EXPECT_EQ(time[4], "4");
  EXPECT_NEAR(std::stod(time[5]), ref["results"][0]["p"].get<double>(),
              1e-3 * ref["results"][0]["p"].get<double>());
  EXPECT_NEAR(std::stod(fail[3]), ref["results"][1]["t"].get<double>(), 1e-3);
  EXPECT_NEAR(std::stod(fail[5]), ref["results"][1]["p"].get<double>(),
              1e-3 * ref["results"][1]["p"].get<double>());
  EXPECT_EQ(markdown_row(md, "mistakes")[3], "-");  // every difference 0: scipy's NaN
  // progress 0 in every session: all censored, so no median and no log-rank evidence; then A
  // completes all but its 330 s session and B completes all
  EXPECT_EQ(markdown_row(md, "A")[1], "0 of 5");
  EXPECT_EQ(markdown_row(md, "A")[3], "-");
  for (UserSession& u : sessions) u.stats.progress = u.stats.duration == 330 ? 0.5 : 1.0;
  write_user_study_report(out, sessions);
  const std::string censored = test::read_text(out / "summary.md");
  EXPECT_EQ(markdown_row(censored, "A")[1], "4 of 5");
  EXPECT_EQ(markdown_row(censored, "A")[2], "307.0 (11.7)");  // 310, 295, 301, 322
  EXPECT_EQ(markdown_row(censored, "A")[3], "310.0");         // S: 0.8, 0.6, 0.4 at 295, 301, 310 s
  EXPECT_EQ(markdown_row(censored, "B")[3], "290.0");         // S: 0.8, 0.6, 0.4 at 280, 285, 290 s
  const std::vector<SurvivalTime> sa{
      {310, true}, {295, true}, {330, false}, {301, true}, {322, true}};
  const std::vector<SurvivalTime> sb{
      {280, true}, {290, true}, {300, true}, {285, true}, {310, true}};
  EXPECT_EQ(markdown_row(censored, "log-rank A vs B")[2],
            fmt::format("p {:.4g}", log_rank_test(sa, sb).p));
  sessions.pop_back();
  EXPECT_THROW(write_user_study_report(out, sessions), DataError);
}

TEST(SvgPlot, BoxesUseNumpyQuartilesAndMatplotlibWhiskers) {
  // quartiles of 1..9 and 30: numpy linear percentiles 3.25, 5.5, 7.75; 30 lies beyond
  // 7.75 + 1.5 x 4.5 = 14.5, so the upper whisker ends at 9
  std::vector<double> v{30, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  const BoxGroup b = box_group("g", v);
  EXPECT_DOUBLE_EQ(b.q1, 3.25);
  EXPECT_DOUBLE_EQ(b.median, 5.5);
  EXPECT_DOUBLE_EQ(b.q3, 7.75);
  EXPECT_DOUBLE_EQ(b.whisker_low, 1.0);
  EXPECT_DOUBLE_EQ(b.whisker_high, 9.0);
  EXPECT_THROW((void)box_group("empty", {}), ConfigError);
  EXPECT_THROW((void)box_plot_svg("p", "t", "y", {{"bad", 0, 2, 1, 3, 4}}), ConfigError);
  EXPECT_THROW((void)line_plot_svg("p", "t", "x", "y", {{"s", {0, 1}, {1}}}), ConfigError);
  // a box spans q1..q3 of a 262 px plot whose axis tops at 10
  const std::string svg = box_plot_svg("p", "t", "y", {b});
  EXPECT_NE(svg.find(R"(height="117.9")"), std::string::npos) << svg;  // 262 * 4.5 / 10
}

}  // namespace
}  // namespace tandem
