#include "tandem/study/data_budget_study.hpp"

#include <fmt/format.h>

#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

void DataBudgetConfig::validate() const {
  if (policies.empty()) throw ConfigError("data-budget: --policy needs at least one run");
  (void)parse_condition(condition, speed);
  require_at_least("data-budget", "episodes", episodes, 1);
  require_at_least("data-budget", "t-exec", t_exec, 1);
  require_at_least("data-budget", "duration", duration_s, 0);
  require_at_least("data-budget", "latency-ms", latency_ms, 0);
  shard.validate("data-budget");
}

namespace {

const char* const kRolloutsHeader =
    "demos,task,episode,seed,progress,total_s,handover_mistakes,manipulation_mistakes,"
    "handover_failures,manipulation_failures";

}  // namespace

std::vector<BudgetRollout> run_data_budget_study(const DataBudgetConfig& c,
                                                 const std::function<void(int, int)>& progress) {
  c.validate();
  std::vector<BudgetRollout> rows;
  std::vector<TrialSpec> specs;
  std::string task;
  std::size_t unit = 0;
  for (const std::filesystem::path& policy : c.policies) {
    const PolicyIdentity id = policy_identity(policy);
    if (!task.empty() && id.task != task) {
      throw ConfigError(fmt::format("data-budget: {} was trained on {}, the first policy on {}",
                                    policy.string(), id.task, task));
    }
    task = id.task;
    for (int k = 0; k < c.episodes; ++k) {
      if (!c.shard.contains(unit++)) continue;
      BudgetRollout r;
      r.demos = id.demos;
      r.task = id.task;
      r.episode = k;
      r.seed = c.seed + static_cast<std::uint64_t>(k);
      rows.push_back(r);
      specs.push_back(task_trial(policy, id.task, trial_person(c.profile, c.population, k, c.seed),
                                 c.duration_s, c.t_exec, parse_condition(c.condition, c.speed),
                                 c.particles, r.seed));
    }
  }
  run_trials(
      specs, {c.basins, c.jobs, c.latency_ms / 1000.0},
      [&](std::size_t i, const RolloutEpisode& e) { rows[i].stats = e.stats; }, progress);
  return rows;
}

void write_data_budget_report(const std::filesystem::path& dir,
                              const std::vector<BudgetRollout>& rollouts) {
  std::string csv = std::string(kRolloutsHeader) + "\n";
  std::map<int, std::vector<BudgetRollout>> cells;
  for (const BudgetRollout& r : rollouts) {
    const sim::EpisodeStats& s = r.stats;
    csv +=
        fmt::format("{},{},{},{},{},{},{},{},{},{}\n", r.demos, r.task, r.episode, r.seed,
                    s.progress, s.duration, s.handover_mistakes, s.mistakes - s.handover_mistakes,
                    s.handover_failures, s.failures - s.handover_failures);
    cells[r.demos].push_back(r);
  }
  write_file_atomic(dir / "rollouts.csv", csv);
  const auto column = [&](int demos, auto field) {
    std::vector<double> v;
    for (const BudgetRollout& r : cells[demos]) v.push_back(field(r.stats));
    return v;
  };
  using S = const sim::EpisodeStats&;
  const auto ho_mistakes = [](S s) { return double(s.handover_mistakes); };
  const auto mp_mistakes = [](S s) { return double(s.mistakes - s.handover_mistakes); };
  const auto ho_failures = [](S s) { return double(s.handover_failures); };
  const auto mp_failures = [](S s) { return double(s.failures - s.handover_failures); };
  const auto progress = [](S s) { return 100.0 * s.progress; };
  ReportTable table{"Per rollout, mean (SD)",
                    {"demos", "rollouts", "progress (%)", "hand-over mistakes",
                     "manipulation mistakes", "hand-over failures", "manipulation failures"},
                    {}};
  std::vector<std::string> groups;
  std::vector<std::vector<double>> hm, mm, hf, mf, pr;
  for (const auto& [demos, rows] : cells) {
    table.rows.push_back(
        {std::to_string(demos), std::to_string(rows.size()), mean_sd(column(demos, progress), 1),
         mean_sd(column(demos, ho_mistakes), 2), mean_sd(column(demos, mp_mistakes), 2),
         mean_sd(column(demos, ho_failures), 2), mean_sd(column(demos, mp_failures), 2)});
    groups.push_back(fmt::format("{} demos", demos));
    hm.push_back(column(demos, ho_mistakes));
    mm.push_back(column(demos, mp_mistakes));
    hf.push_back(column(demos, ho_failures));
    mf.push_back(column(demos, mp_failures));
    pr.push_back(column(demos, progress));
  }
  const std::string task = rollouts.empty() ? "" : rollouts.front().task;
  write_report_page(
      dir, {"Data budget",
            fmt::format("{} {} rollouts with a held-out person, per number of training "
                        "demonstrations; mistakes and failures split into hand-over and "
                        "manipulation.",
                        rollouts.size(), task),
            {"rollouts.csv"},
            {table},
            {{"plot-errors", "errors.svg", "Mistakes and failures per rollout by data budget"},
             {"plot-progress", "progress.svg", "Progress per rollout by data budget"}}});
  write_file_atomic(
      dir / "errors.svg",
      grouped_bar_svg(
          "errors", "Mistakes and failures per rollout", "count", groups,
          {bar_series("hand-over mistakes", hm), bar_series("manipulation mistakes", mm),
           bar_series("hand-over failures", hf), bar_series("manipulation failures", mf)}));
  write_file_atomic(dir / "progress.svg",
                    grouped_bar_svg("progress", "Progress per rollout", "progress (%)", groups,
                                    {bar_series("progress", pr)}));
}

std::vector<BudgetRollout> read_budget_rollouts(const std::filesystem::path& file) {
  const CsvRecords csv = read_csv_records(file, split_csv_line(kRolloutsHeader));
  std::vector<BudgetRollout> rows;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    BudgetRollout r{
        csv.integer(i, 0), csv.text(i, 1), csv.integer(i, 2), csv.unsigned_integer(i, 3), {}};
    r.stats.progress = csv.number(i, 4);
    r.stats.duration = csv.number(i, 5);
    r.stats.handover_mistakes = csv.integer(i, 6);
    r.stats.mistakes = r.stats.handover_mistakes + csv.integer(i, 7);
    r.stats.handover_failures = csv.integer(i, 8);
    r.stats.failures = r.stats.handover_failures + csv.integer(i, 9);
    rows.push_back(std::move(r));
  }
  return rows;
}

}  // namespace tandem
