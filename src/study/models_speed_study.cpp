#include "tandem/study/models_speed_study.hpp"

#include <fmt/format.h>

#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

void ModelsSpeedConfig::validate() const {
  if (policies.empty()) throw ConfigError("models-speed: --policy needs at least one run");
  if (conditions.empty()) throw ConfigError("models-speed: --conditions is empty");
  for (const std::string& c : conditions) (void)parse_condition(c, speed);
  require_at_least("models-speed", "episodes", episodes, 1);
  require_at_least("models-speed", "t-exec", t_exec, 1);
  require_at_least("models-speed", "duration", duration_s, 0);
  require_at_least("models-speed", "latency-ms", latency_ms, 0);
  shard.validate("models-speed");
}

namespace {

const char* const kRolloutsHeader =
    "task,model,condition,episode,seed,progress,total_s,robot_s,human_s,mistakes,failures,"
    "wrong_commitments,false_starts";

}  // namespace

std::vector<ModelRollout> run_models_speed_study(const ModelsSpeedConfig& c,
                                                 const std::function<void(int, int)>& progress) {
  c.validate();
  std::vector<ModelRollout> rows;
  std::vector<TrialSpec> specs;
  std::size_t unit = 0;
  for (const std::filesystem::path& policy : c.policies) {
    const PolicyIdentity id = policy_identity(policy);
    for (const std::string& condition : c.conditions) {
      for (int k = 0; k < c.episodes; ++k) {
        if (!c.shard.contains(unit++)) continue;
        ModelRollout r;
        r.task = id.task;
        r.family = id.family;
        r.condition = condition;
        r.episode = k;
        r.seed = c.seed + static_cast<std::uint64_t>(k);
        rows.push_back(r);
        specs.push_back(task_trial(
            policy, id.task, trial_person(c.profile, c.population, k, c.seed), c.duration_s,
            c.t_exec, parse_condition(condition, c.speed), c.particles, r.seed));
      }
    }
  }
  run_trials(
      specs, {c.basins, c.jobs, c.latency_ms / 1000.0},
      [&](std::size_t i, const RolloutEpisode& e) { rows[i].stats = e.stats; }, progress);
  return rows;
}

void write_models_speed_report(const std::filesystem::path& dir,
                               const std::vector<ModelRollout>& rollouts) {
  std::string csv = std::string(kRolloutsHeader) + "\n";
  // cells in first-seen order: task, model, condition
  std::vector<std::tuple<std::string, std::string, std::string>> keys;
  std::map<std::tuple<std::string, std::string, std::string>, std::vector<ModelRollout>> cells;
  for (const ModelRollout& r : rollouts) {
    const sim::EpisodeStats& s = r.stats;
    csv += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{}\n", r.task, r.family, r.condition,
                       r.episode, r.seed, s.progress, s.duration, s.robot_active, s.human_wait,
                       s.mistakes, s.failures, s.wrong_commitments, s.false_starts);
    const auto key = std::tuple(r.task, r.family, r.condition);
    if (!cells.count(key)) keys.push_back(key);
    cells[key].push_back(r);
  }
  write_file_atomic(dir / "rollouts.csv", csv);
  const auto column = [&](const auto& key, auto field) {
    std::vector<double> v;
    for (const ModelRollout& r : cells[key]) v.push_back(field(r.stats));
    return v;
  };
  using S = const sim::EpisodeStats&;
  ReportTable table{
      "Rollouts per task, model and condition (mean (SD) per rollout)",
      {"task", "model", "condition", "rollouts", "progress (%)", "total time (s)", "robot time (s)",
       "human wait (s)", "mistakes", "failures", "wrong commitments", "false starts"},
      {}};
  for (const auto& key : keys) {
    const auto& [task, family, condition] = key;
    table.rows.push_back({task, family, condition, std::to_string(cells[key].size()),
                          mean_sd(column(key, [](S s) { return 100.0 * s.progress; }), 1),
                          mean_sd(column(key, [](S s) { return s.duration; }), 1),
                          mean_sd(column(key, [](S s) { return s.robot_active; }), 1),
                          mean_sd(column(key, [](S s) { return s.human_wait; }), 1),
                          mean_sd(column(key, [](S s) { return double(s.mistakes); }), 2),
                          mean_sd(column(key, [](S s) { return double(s.failures); }), 2),
                          mean_sd(column(key, [](S s) { return double(s.wrong_commitments); }), 2),
                          mean_sd(column(key, [](S s) { return double(s.false_starts); }), 2)});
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
  // groups: task and model (labelled on two lines); one bar per condition
  std::vector<std::pair<std::string, std::string>> task_models;
  std::vector<std::string> groups;
  std::vector<std::string> conditions;
  for (const auto& [task, family, condition] : keys) {
    const auto tm = std::pair(task, family);
    if (std::find(task_models.begin(), task_models.end(), tm) == task_models.end()) {
      task_models.push_back(tm);
      groups.push_back(task + "\n" + family);
    }
    if (std::find(conditions.begin(), conditions.end(), condition) == conditions.end())
      conditions.push_back(condition);
  }
  const auto series = [&](auto field) {
    std::vector<BarSeries> out;
    for (const std::string& condition : conditions) {
      std::vector<std::vector<double>> values;
      for (const auto& [task, family] : task_models)
        values.push_back(column(std::tuple(task, family, condition), field));
      out.push_back(bar_series(condition, values));
    }
    return out;
  };
  write_file_atomic(dir / "time.svg",
                    grouped_bar_svg("time", "Total time per rollout", "time (s)", groups,
                                    series([](S s) { return s.duration; })));
  write_file_atomic(dir / "progress.svg",
                    grouped_bar_svg("progress", "Progress per rollout", "progress (%)", groups,
                                    series([](S s) { return 100.0 * s.progress; })));
}

std::vector<ModelRollout> read_model_rollouts(const std::filesystem::path& file) {
  const CsvRecords csv = read_csv_records(file, split_csv_line(kRolloutsHeader));
  std::vector<ModelRollout> rows;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    ModelRollout r{csv.text(i, 0),
                   csv.text(i, 1),
                   csv.text(i, 2),
                   csv.integer(i, 3),
                   csv.unsigned_integer(i, 4),
                   {}};
    r.stats.progress = csv.number(i, 5);
    r.stats.duration = csv.number(i, 6);
    r.stats.robot_active = csv.number(i, 7);
    r.stats.human_wait = csv.number(i, 8);
    r.stats.mistakes = csv.integer(i, 9);
    r.stats.failures = csv.integer(i, 10);
    r.stats.wrong_commitments = csv.integer(i, 11);
    r.stats.false_starts = csv.integer(i, 12);
    rows.push_back(std::move(r));
  }
  return rows;
}

}  // namespace tandem
