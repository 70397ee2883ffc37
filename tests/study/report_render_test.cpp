// Every study's index.html in headless Chromium (Debian's chromium): it loads without console
// errors and every plot is in the DOM as a loaded image. The reports come from fixed results, so
// the test needs no simulator time.

#include <gtest/gtest.h>

#include "oracle.hpp"
#include "tandem/study/data_budget_study.hpp"
#include "tandem/study/false_commitment_study.hpp"
#include "tandem/study/jerk_study.hpp"
#include "tandem/study/models_speed_study.hpp"
#include "tandem/study/people_report.hpp"
#include "tandem/study/people_study.hpp"
#include "tandem/study/transitions_study.hpp"
#include "tandem/study/user_study.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

TEST(StudyReports, RenderInHeadlessChromiumWithEveryPlotLoaded) {
  const fs::path root = test::temp_dir();
  std::vector<IdleTrialResult> idle;
  for (const char* c : {"speed", "speed+steer+pull"})
    for (int t : {4, 16})
      for (int k = 0; k < 2; ++k) idle.push_back({c, t, k, std::uint64_t(k), 0.5 * t + k, k, k});
  write_false_commitment_report(root / "false-commitments", idle);
  std::vector<HandoverJerk> jerk;
  for (int t : {4, 16}) {
    HandoverJerk h{t, 0, 0, true, 10.0, {}, {}, {}, {}};
    for (int i = 0; i < 50; ++i) {
      h.time.push_back(0.05 * i);
      h.jerk.push_back(1.0 + (i * 7 % 13) / double(t));
      h.executed_time.push_back(0.1 * i);
      h.executed_jerk.push_back(2.0 + (i * 5 % 11) / double(t));
    }
    jerk.push_back(h);
  }
  write_jerk_report(root / "jerk", jerk);
  const auto stats = [](double duration, int mistakes, int failures) {
    sim::EpisodeStats s;
    s.duration = duration;
    s.progress = 0.5;
    s.robot_active = 0.6 * duration;
    s.mistakes = s.handover_mistakes = mistakes;
    s.failures = failures;
    return s;
  };
  std::vector<ModelRollout> models;
  for (const char* family : {"dit", "flow"})
    for (const char* condition : {"base", "speed"})
      for (int k = 0; k < 2; ++k)
        models.push_back(
            {"mini-chair", family, condition, k, std::uint64_t(k), stats(100 + k, k, 0)});
  write_models_speed_report(root / "models-speed", models);
  std::vector<BudgetRollout> budget;
  for (int demos : {20, 40})
    for (int k = 0; k < 2; ++k)
      budget.push_back({demos, "radio", k, std::uint64_t(k), stats(300, k + 1, k)});
  write_data_budget_report(root / "data-budget", budget);
  std::vector<UserSession> users;
  for (int p = 0; p < 4; ++p) {
    users.push_back({p, "x", p % 2, "T_a=4 speed", 0, stats(300 + p, p % 2, 1)});
    users.push_back({p, "x", 1 - p % 2, "T_a=12 speed+steer+pull", 0, stats(280 - p, 0, 0)});
  }
  write_user_study_report(root / "user-study", users);
  std::vector<PersonOutcome> people;
  for (const char* name : {"new-inside", "new-outside"})
    for (int k = 0; k < 3; ++k) {
      sim::EpisodeStats s = stats(200, k, 0);
      s.success = k != 1;
      people.push_back({sim::population_by_name(name).person(k, 0), std::uint64_t(k), s});
    }
  write_people_report(root / "people", "tandem rollout: people", people,
                      sim::population_by_name("demonstrators"));
  std::vector<PeopleRollout> study;
  for (const char* policy : {"three", "population"})
    for (int k = 0; k < 3; ++k) {
      PeopleRollout r{policy,
                      "mini-chair",
                      k,
                      std::uint64_t(k),
                      sim::population_by_name("new-inside").person(k, 0),
                      true,
                      stats(200, k, 0)};
      r.stats.success = k != 1;
      study.push_back(r);
    }
  write_people_study_report(root / "people-study", study);
  std::vector<TransitionTrialResult> transitions;
  for (const char* kind : {"idle", "task"})
    for (const char* strategy : {"align", "rtc+steer+pull"})
      for (double latency : {0.0, 300.0}) {
        TransitionTrialResult r;
        r.kind = kind;
        r.strategy = strategy;
        r.latency_ms = latency;
        r.drift_m = 0.1 + latency / 1000.0;
        r.false_commitments = latency > 0 ? 2 : 0;
        r.jerk = 3.0;
        r.completed = true;
        r.time_s = 200.0;
        r.chunks = 40;
        transitions.push_back(r);
      }
  write_transitions_report(root / "transitions", transitions);

  const std::map<std::string, std::vector<std::string>> plots{
      {"false-commitments", {"plot-drift", "plot-false-commitments"}},
      {"jerk", {"plot-jerk-box", "plot-jerk-kde", "plot-executed-jerk-box"}},
      {"models-speed", {"plot-time", "plot-progress"}},
      {"people", {"people-plot"}},
      {"people-study", {"plot-completion", "plot-errors", "plot-people-0", "plot-people-1"}},
      {"data-budget", {"plot-errors", "plot-progress"}},
      {"transitions",
       {"plot-false_commitments", "plot-drift", "plot-idle_jerk", "plot-task_time",
        "plot-task_jerk"}},
      {"user-study", {"plot-time", "plot-events"}}};
  nlohmann::json pages = nlohmann::json::array();
  for (const auto& [study, ids] : plots) pages.push_back((root / study / "index.html").string());
  const nlohmann::json answer =
      test::run_python_json(TANDEM_RENDER_REPORT, {{"pages", pages}},
                            "is Debian's chromium installed? run scripts/install-deps");
  ASSERT_EQ(answer["pages"].size(), plots.size());
  std::size_t i = 0;
  for (const auto& [study, ids] : plots) {
    const nlohmann::json& page = answer["pages"][i++];
    SCOPED_TRACE(study);
    ASSERT_FALSE(page["result"].is_null()) << page.dump(2);
    EXPECT_EQ(page["console"].size(), 0U) << page["console"].dump(2);
    EXPECT_NE(page["result"]["title"].get<std::string>().find("tandem"), std::string::npos);
    std::vector<std::string> seen;
    for (const nlohmann::json& img : page["result"]["images"]) {
      seen.push_back(img["id"].get<std::string>());
      EXPECT_TRUE(img["complete"].get<bool>()) << img.dump();
      EXPECT_GT(img["width"].get<int>(), 0) << img.dump() << ": the SVG did not load";
    }
    EXPECT_EQ(seen, ids);
  }
}

}  // namespace
}  // namespace tandem
