#include "tandem/study/data_budget_study.hpp"

#include <fmt/format.h>

#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

void DataBudgetConfig::validate() const {
  if (policies.empty()) throw ConfigError("data-budget: --policy needs at least one run");
  (void)parse_condition(condition, speed);
  if (episodes < 1)
    throw ConfigError(fmt::format("data-budget: --episodes must be >= 1, got {}", episodes));
  if (t_exec < 1) throw ConfigError(fmt::format("data-budget: T_a must be >= 1, got {}", t_exec));
  if (duration_s < 0.0)
    throw ConfigError(fmt::format("data-budget: --duration must be >= 0, got {}", duration_s));
}

std::vector<BudgetRollout> run_data_budget_study(const DataBudgetConfig& c,
                                                 const std::function<void(int, int)>& progress) {
  c.validate();
  std::vector<BudgetRollout> rows;
  std::vector<TrialSpec> specs;
  std::string task;
  for (const std::filesystem::path& policy : c.policies) {
    const PolicyIdentity id = policy_identity(policy);
    if (!task.empty() && id.task != task) {
      throw ConfigError(fmt::format("data-budget: {} was trained on {}, the first policy on {}",
                                    policy.string(), id.task, task));
    }
    task = id.task;
    for (int k = 0; k < c.episodes; ++k) {
      BudgetRollout r;
      r.demos = id.demos;
      r.task = id.task;
      r.episode = k;
      r.seed = c.seed + static_cast<std::uint64_t>(k);
      rows.push_back(r);
      TrialSpec s;
      s.policy = policy;
      s.task = id.task;
      s.person = sim::profile_by_name(c.profile);
      s.time_limit_s = c.duration_s;
      s.t_exec = c.t_exec;
      s.condition = parse_condition(c.condition, c.speed);
      s.particles = c.particles;
      s.seed = r.seed;
      specs.push_back(std::move(s));
    }
  }
  run_trials(
      specs, {c.basins, c.jobs},
      [&](std::size_t i, const RolloutEpisode& e) {
        BudgetRollout& r = rows[i];
        r.progress = e.stats.progress;
        r.total_s = e.stats.duration;
        r.handover_mistakes = e.stats.handover_mistakes;
        r.manipulation_mistakes = e.stats.mistakes - e.stats.handover_mistakes;
        r.handover_failures = e.stats.handover_failures;
        r.manipulation_failures = e.stats.failures - e.stats.handover_failures;
      },
      progress);
  return rows;
}

void write_data_budget_report(const std::filesystem::path& dir,
                              const std::vector<BudgetRollout>& rollouts) {
  std::string csv =
      "demos,task,episode,seed,progress,total_s,handover_mistakes,manipulation_mistakes,"
      "handover_failures,manipulation_failures\n";
  std::map<int, std::vector<BudgetRollout>> cells;
  for (const BudgetRollout& r : rollouts) {
    csv += fmt::format("{},{},{},{},{:.6f},{:.6f},{},{},{},{}\n", r.demos, r.task, r.episode,
                       r.seed, r.progress, r.total_s, r.handover_mistakes, r.manipulation_mistakes,
                       r.handover_failures, r.manipulation_failures);
    cells[r.demos].push_back(r);
  }
  write_file_atomic(dir / "rollouts.csv", csv);
  const auto column = [&](int demos, auto field) {
    std::vector<double> v;
    for (const BudgetRollout& r : cells[demos]) v.push_back(field(r));
    return v;
  };
  const auto ho_mistakes = [](const BudgetRollout& r) { return double(r.handover_mistakes); };
  const auto mp_mistakes = [](const BudgetRollout& r) { return double(r.manipulation_mistakes); };
  const auto ho_failures = [](const BudgetRollout& r) { return double(r.handover_failures); };
  const auto mp_failures = [](const BudgetRollout& r) { return double(r.manipulation_failures); };
  const auto progress = [](const BudgetRollout& r) { return 100.0 * r.progress; };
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

}  // namespace tandem
