#include "tandem/study/false_commitment_study.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <map>
#include <set>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/sim/profile.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

const std::vector<std::string>& false_commitment_conditions() {
  static const std::vector<std::string> names{"speed", "speed+pull", "speed+steer",
                                              "speed+steer+pull"};
  return names;
}

namespace {

int condition_rank(const std::string& name) {
  const auto& all = false_commitment_conditions();
  return static_cast<int>(std::find(all.begin(), all.end(), name) - all.begin());
}

bool in_grid_order(const IdleTrialResult& a, const IdleTrialResult& b) {
  return std::tuple(condition_rank(a.condition), a.t_exec, a.trial) <
         std::tuple(condition_rank(b.condition), b.t_exec, b.trial);
}

}  // namespace

void FalseCommitmentConfig::validate() const {
  if (t_exec.empty()) throw ConfigError("false-commitments: --t-exec needs at least one T_a");
  for (int t : t_exec) {
    if (t < 1) throw ConfigError(fmt::format("false-commitments: T_a must be >= 1, got {}", t));
  }
  if (conditions.empty()) throw ConfigError("false-commitments: --conditions is empty");
  for (const std::string& name : conditions) {
    if (condition_rank(name) == static_cast<int>(false_commitment_conditions().size())) {
      throw ConfigError(fmt::format(
          "false-commitments: unknown condition \"{}\" (speed, speed+pull, speed+steer, "
          "speed+steer+pull)",
          name));
    }
  }
  if (trials < 1)
    throw ConfigError(fmt::format("false-commitments: --trials must be >= 1, got {}", trials));
  if (!(duration_s > 0.0))
    throw ConfigError(
        fmt::format("false-commitments: --duration must be positive, got {}", duration_s));
  if (jobs < 1)
    throw ConfigError(fmt::format("false-commitments: --jobs must be >= 1, got {}", jobs));
  require_at_least("false-commitments", "latency-ms", latency_ms, 0);
  shard.validate("false-commitments");
}

std::vector<IdleTrialResult> false_commitment_trials(const FalseCommitmentConfig& c) {
  c.validate();
  std::vector<IdleTrialResult> trials;
  std::size_t k = 0;
  for (const std::string& condition : c.conditions) {
    for (int t : c.t_exec) {
      for (int trial = 0; trial < c.trials; ++trial) {
        if (!c.shard.contains(k++)) continue;
        trials.push_back({condition, t, trial, c.seed + static_cast<std::uint64_t>(trial)});
      }
    }
  }
  return trials;
}

std::vector<IdleTrialResult> run_false_commitment_study(
    const FalseCommitmentConfig& c, const std::function<void(int, int)>& progress) {
  std::vector<IdleTrialResult> results = false_commitment_trials(c);
  std::vector<TrialSpec> specs;
  for (const IdleTrialResult& r : results) {
    TrialSpec t = task_trial(c.policy, "mini-chair",
                             trial_person(c.profile, c.population, r.trial, c.seed), c.duration_s,
                             r.t_exec, parse_condition(r.condition, c.speed), c.particles, r.seed);
    t.idle = true;
    specs.push_back(std::move(t));
  }
  run_trials(
      specs, {c.basins, c.jobs, c.latency_ms / 1000.0},
      [&](std::size_t i, const RolloutEpisode& e) {
        results[i].drift_m = e.stats.path_length;
        results[i].false_commitments = e.stats.false_commitments;
        results[i].false_starts = e.stats.false_starts;
      },
      progress);
  return results;
}

const char* trials_csv_header() {
  return "condition,t_exec,trial,seed,drift_m,false_commitments,false_starts";
}

std::vector<IdleTrialResult> read_trials_csv(const std::filesystem::path& file) {
  const CsvRecords csv = read_csv_records(file, split_csv_line(trials_csv_header()));
  std::vector<IdleTrialResult> out;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    IdleTrialResult r{
        csv.text(i, 0),   csv.integer(i, 1), csv.integer(i, 2), csv.unsigned_integer(i, 3),
        csv.number(i, 4), csv.integer(i, 5), csv.integer(i, 6)};
    if (condition_rank(r.condition) == static_cast<int>(false_commitment_conditions().size())) {
      throw DataError(
          fmt::format("{}:{}: column 'condition': expected speed, speed+pull, speed+steer or "
                      "speed+steer+pull, got '{}'",
                      file.string(), csv.line_numbers[i], r.condition));
    }
    out.push_back(r);
  }
  return out;
}

void write_false_commitment_report(const std::filesystem::path& dir,
                                   std::vector<IdleTrialResult> trials) {
  std::sort(trials.begin(), trials.end(), in_grid_order);
  std::string csv = std::string(trials_csv_header()) + "\n";
  std::vector<std::string> conditions;
  std::set<int> t_set;
  std::map<std::pair<std::string, int>, std::vector<IdleTrialResult>> cells;
  for (const IdleTrialResult& r : trials) {
    csv += fmt::format("{},{},{},{},{:.17g},{},{}\n", r.condition, r.t_exec, r.trial, r.seed,
                       r.drift_m, r.false_commitments, r.false_starts);
    if (std::find(conditions.begin(), conditions.end(), r.condition) == conditions.end())
      conditions.push_back(r.condition);
    t_set.insert(r.t_exec);
    cells[{r.condition, r.t_exec}].push_back(r);
  }
  write_file_atomic(dir / "trials.csv", csv);
  const std::vector<int> t_exec(t_set.begin(), t_set.end());
  const auto column = [&](const std::string& c, int t, auto field) {
    std::vector<double> v;
    for (const IdleTrialResult& r : cells[{c, t}]) v.push_back(field(r));
    return v;
  };
  const auto drift = [](const IdleTrialResult& r) { return r.drift_m; };
  const auto commitments = [](const IdleTrialResult& r) { return double(r.false_commitments); };
  const auto starts = [](const IdleTrialResult& r) { return double(r.false_starts); };
  ReportPage page{"False commitments in idle trials",
                  fmt::format("{} idle trials at the Mini-Chair pre-hand-over boundary (robot "
                              "holding the seat screwdriver, the person positioning the seat and "
                              "never asking); mean (SD) per trial.",
                              trials.size()),
                  {"trials.csv"},
                  {},
                  {{"plot-drift", "drift.svg", "Waiting drift per condition and T_a"},
                   {"plot-false-commitments", "false_commitments.svg",
                    "False commitments per condition and T_a"}}};
  const auto table = [&](const char* title, auto field, int decimals) {
    ReportTable t{title, {"T_a"}, {}};
    for (const std::string& c : conditions) t.header.push_back(c);
    for (int t_a : t_exec) {
      std::vector<std::string> row{std::to_string(t_a)};
      for (const std::string& c : conditions)
        row.push_back(mean_sd(column(c, t_a, field), decimals));
      t.rows.push_back(std::move(row));
    }
    page.tables.push_back(std::move(t));
  };
  table("Waiting drift (m)", drift, 3);
  table("False commitments", commitments, 2);
  table("False starts", starts, 2);
  write_report_page(dir, page);

  std::vector<std::string> groups;
  for (int t : t_exec) groups.push_back(fmt::format("T_a = {}", t));
  const auto series = [&](auto field) {
    std::vector<BarSeries> out;
    for (const std::string& c : conditions) {
      std::vector<std::vector<double>> values;
      for (int t : t_exec) values.push_back(column(c, t, field));
      out.push_back(bar_series(c, values));
    }
    return out;
  };
  write_file_atomic(dir / "drift.svg", grouped_bar_svg("drift", "Waiting drift per idle trial",
                                                       "drift (m)", groups, series(drift)));
  write_file_atomic(dir / "false_commitments.svg",
                    grouped_bar_svg("false_commitments", "False commitments per idle trial",
                                    "false commitments", groups, series(commitments)));
}

}  // namespace tandem
