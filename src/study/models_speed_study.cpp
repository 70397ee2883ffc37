#include "tandem/study/models_speed_study.hpp"

#include <fmt/format.h>

#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

void ModelsSpeedConfig::validate() const {
  if (policies.empty()) throw ConfigError("models-speed: --policy needs at least one run");
  if (conditions.empty()) throw ConfigError("models-speed: --conditions is empty");
  for (const std::string& c : conditions) (void)parse_condition(c, speed);
  if (episodes < 1)
    throw ConfigError(fmt::format("models-speed: --episodes must be >= 1, got {}", episodes));
  if (t_exec < 1) throw ConfigError(fmt::format("models-speed: T_a must be >= 1, got {}", t_exec));
  if (duration_s < 0.0)
    throw ConfigError(fmt::format("models-speed: --duration must be >= 0, got {}", duration_s));
}

std::vector<ModelRollout> run_models_speed_study(const ModelsSpeedConfig& c,
                                                 const std::function<void(int, int)>& progress) {
  c.validate();
  std::vector<ModelRollout> rows;
  std::vector<TrialSpec> specs;
  for (const std::filesystem::path& policy : c.policies) {
    const PolicyIdentity id = policy_identity(policy);
    for (const std::string& condition : c.conditions) {
      for (int k = 0; k < c.episodes; ++k) {
        ModelRollout r;
        r.task = id.task;
        r.family = id.family;
        r.condition = condition;
        r.episode = k;
        r.seed = c.seed + static_cast<std::uint64_t>(k);
        rows.push_back(r);
        TrialSpec s;
        s.policy = policy;
        s.task = id.task;
        s.person = sim::profile_by_name(c.profile);
        s.time_limit_s = c.duration_s;
        s.t_exec = c.t_exec;
        s.condition = parse_condition(condition, c.speed);
        s.particles = c.particles;
        s.seed = r.seed;
        specs.push_back(std::move(s));
      }
    }
  }
  run_trials(
      specs, {c.basins, c.jobs},
      [&](std::size_t i, const RolloutEpisode& e) {
        ModelRollout& r = rows[i];
        r.progress = e.stats.progress;
        r.total_s = e.stats.duration;
        r.robot_s = e.stats.robot_active;
        r.human_s = e.stats.human_wait;
        r.mistakes = e.stats.mistakes;
        r.failures = e.stats.failures;
        r.wrong_commitments = e.stats.wrong_commitments;
        r.false_starts = e.stats.false_starts;
      },
      progress);
  return rows;
}

void write_models_speed_report(const std::filesystem::path& dir,
                               const std::vector<ModelRollout>& rollouts) {
  std::string csv =
      "task,model,condition,episode,seed,progress,total_s,robot_s,human_s,mistakes,failures,"
      "wrong_commitments,false_starts\n";
  // cells in first-seen order: task, model, condition
  std::vector<std::tuple<std::string, std::string, std::string>> keys;
  std::map<std::tuple<std::string, std::string, std::string>, std::vector<ModelRollout>> cells;
  for (const ModelRollout& r : rollouts) {
    csv += fmt::format("{},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{},{},{},{}\n", r.task, r.family,
                       r.condition, r.episode, r.seed, r.progress, r.total_s, r.robot_s, r.human_s,
                       r.mistakes, r.failures, r.wrong_commitments, r.false_starts);
    const auto key = std::tuple(r.task, r.family, r.condition);
    if (!cells.count(key)) keys.push_back(key);
    cells[key].push_back(r);
  }
  write_file_atomic(dir / "rollouts.csv", csv);
  const auto column = [&](const auto& key, auto field) {
    std::vector<double> v;
    for (const ModelRollout& r : cells[key]) v.push_back(field(r));
    return v;
  };
  ReportTable table{
      "Rollouts per task, model and condition (mean (SD) per rollout)",
      {"task", "model", "condition", "rollouts", "progress (%)", "total time (s)", "robot time (s)",
       "human wait (s)", "mistakes", "failures", "wrong commitments", "false starts"},
      {}};
  for (const auto& key : keys) {
    const auto& [task, family, condition] = key;
    table.rows.push_back(
        {task, family, condition, std::to_string(cells[key].size()),
         mean_sd(column(key, [](const ModelRollout& r) { return 100.0 * r.progress; }), 1),
         mean_sd(column(key, [](const ModelRollout& r) { return r.total_s; }), 1),
         mean_sd(column(key, [](const ModelRollout& r) { return r.robot_s; }), 1),
         mean_sd(column(key, [](const ModelRollout& r) { return r.human_s; }), 1),
         mean_sd(column(key, [](const ModelRollout& r) { return double(r.mistakes); }), 2),
         mean_sd(column(key, [](const ModelRollout& r) { return double(r.failures); }), 2),
         mean_sd(column(key, [](const ModelRollout& r) { return double(r.wrong_commitments); }), 2),
         mean_sd(column(key, [](const ModelRollout& r) { return double(r.false_starts); }), 2)});
  }
  write_report_page(
      dir, {"Models and speed-up",
            fmt::format("{} rollouts with a held-out person: each policy on the task it was "
                        "trained on, at the demonstration rate (base) and sped up.",
                        rollouts.size()),
            {"rollouts.csv"},
            {table},
            {{"plot-time", "time.svg", "Total time per task and model, by condition"},
             {"plot-progress", "progress.svg", "Progress per task and model, by condition"}}});
  // groups: task / model; one bar per condition
  std::vector<std::string> groups;
  std::vector<std::string> conditions;
  for (const auto& [task, family, condition] : keys) {
    const std::string g = task + " / " + family;
    if (std::find(groups.begin(), groups.end(), g) == groups.end()) groups.push_back(g);
    if (std::find(conditions.begin(), conditions.end(), condition) == conditions.end())
      conditions.push_back(condition);
  }
  const auto series = [&](auto field) {
    std::vector<BarSeries> out;
    for (const std::string& condition : conditions) {
      std::vector<std::vector<double>> values;
      for (const std::string& g : groups) {
        const std::size_t cut = g.find(" / ");
        values.push_back(column(std::tuple(g.substr(0, cut), g.substr(cut + 3), condition), field));
      }
      out.push_back(bar_series(condition, values));
    }
    return out;
  };
  write_file_atomic(dir / "time.svg",
                    grouped_bar_svg("time", "Total time per rollout", "time (s)", groups,
                                    series([](const ModelRollout& r) { return r.total_s; })));
  write_file_atomic(
      dir / "progress.svg",
      grouped_bar_svg("progress", "Progress per rollout", "progress (%)", groups,
                      series([](const ModelRollout& r) { return 100.0 * r.progress; })));
}

}  // namespace tandem
