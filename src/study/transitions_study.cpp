#include "tandem/study/transitions_study.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <map>
#include <tuple>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/metrics/jerk.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

TransitionCell parse_transition_cell(const std::string& name) {
  TransitionCell cell;
  std::string base = name;
  const auto strip = [&](const std::string& suffix) {
    if (base.size() > suffix.size() && base.ends_with(suffix)) {
      base.resize(base.size() - suffix.size());
      return true;
    }
    return false;
  };
  cell.pull = strip("+pull");
  cell.steer = strip("+steer");
  cell.strategy = transition_strategy(base);
  cell.strategy.name = name;
  return cell;
}

void TransitionsConfig::validate() const {
  const char* study = "transitions";
  if (strategies.empty()) throw ConfigError("transitions: --strategies is empty");
  bool steered = false;
  for (const std::string& s : strategies) {
    const TransitionCell cell = parse_transition_cell(s);
    steered = steered || cell.steer || cell.pull;
  }
  if (steered && basins.empty())
    throw ConfigError("transitions: a +steer or +pull strategy needs --basins basins.json");
  if (latency_ms.empty()) throw ConfigError("transitions: --latency-ms needs at least one value");
  for (double l : latency_ms) require_at_least(study, "latency-ms", l, 0);
  require_at_least(study, "idle-trials", idle_trials, 0);
  require_at_least(study, "task-trials", task_trials, 0);
  if (idle_trials + task_trials < 1)
    throw ConfigError("transitions: --idle-trials and --task-trials are both 0");
  if (!(duration_s > 0.0))
    throw ConfigError(fmt::format("transitions: --duration must be positive, got {}", duration_s));
  require_at_least(study, "task-time-limit", task_time_limit_s, 0);
  require_at_least(study, "t-exec", t_exec, 1);
  if (!(speed > 0.0))
    throw ConfigError(fmt::format("transitions: --speed must be positive, got {}", speed));
  require_at_least(study, "particles", particles, 1);
  require_at_least(study, "jobs", jobs, 1);
  shard.validate(study);
}

namespace {

const char* const kKinds[] = {"idle", "task"};

int kind_rank(const std::string& kind) { return kind == "idle" ? 0 : 1; }

}  // namespace

std::vector<TransitionTrialResult> transitions_trials(const TransitionsConfig& c) {
  c.validate();
  std::vector<TransitionTrialResult> out;
  std::size_t k = 0;
  for (const char* kind : kKinds) {
    const int n = kind_rank(kind) == 0 ? c.idle_trials : c.task_trials;
    for (const std::string& strategy : c.strategies) {
      for (double latency : c.latency_ms) {
        for (int trial = 0; trial < n; ++trial) {
          if (!c.shard.contains(k++)) continue;
          TransitionTrialResult r;
          r.kind = kind;
          r.strategy = strategy;
          r.latency_ms = latency;
          r.trial = trial;
          r.seed = c.seed + static_cast<std::uint64_t>(trial);
          out.push_back(r);
        }
      }
    }
  }
  return out;
}

std::vector<TransitionTrialResult> run_transitions_study(
    const TransitionsConfig& c, const std::function<void(int, int)>& progress) {
  std::vector<TransitionTrialResult> results = transitions_trials(c);
  std::vector<TrialSpec> specs;
  for (const TransitionTrialResult& r : results) {
    const TransitionCell cell = parse_transition_cell(r.strategy);
    const bool idle = r.kind == "idle";
    StudyCondition condition{cell.steer || cell.pull ? "speed+steer+pull" : "speed", c.speed,
                             cell.steer, cell.pull};
    TrialSpec t = task_trial(
        c.policy, "mini-chair", trial_person(c.profile, c.population, r.trial, c.seed),
        idle ? c.duration_s : c.task_time_limit_s, c.t_exec, condition, c.particles, r.seed);
    t.idle = idle;
    t.transition = cell.strategy;
    t.latency_s = r.latency_ms / 1000.0;
    t.weak_policy = c.weak_policy;
    specs.push_back(std::move(t));
  }
  run_trials(
      specs, {c.basins, c.jobs, 0.0},
      [&](std::size_t i, const RolloutEpisode& e) {
        TransitionTrialResult& r = results[i];
        r.drift_m = e.stats.path_length;
        r.false_commitments = e.stats.false_commitments;
        r.false_starts = e.stats.false_starts;
        if (e.executed.size() >= 7)
          r.jerk = jerk(e.executed_positions(), e.executed_times()).magnitude.mean();
        r.completed = e.stats.success;
        r.time_s = e.stats.duration;
        r.failures = e.stats.failures;
        r.handover_collisions = e.stats.handover_collisions;
        r.chunks = e.chunks;
      },
      progress);
  return results;
}

namespace {

const char* const kHeader =
    "kind,strategy,latency_ms,trial,seed,drift_m,false_commitments,false_starts,jerk,completed,"
    "time_s,failures,handover_collisions,chunks";

}  // namespace

std::vector<TransitionTrialResult> read_transition_trials(const std::filesystem::path& file) {
  const CsvRecords csv = read_csv_records(file, split_csv_line(kHeader));
  std::vector<TransitionTrialResult> out;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    TransitionTrialResult r;
    r.kind = csv.text(i, 0);
    if (r.kind != "idle" && r.kind != "task") {
      throw DataError(fmt::format("{}:{}: column 'kind': expected idle or task, got '{}'",
                                  file.string(), csv.line_numbers[i], r.kind));
    }
    r.strategy = csv.text(i, 1);
    try {
      (void)parse_transition_cell(r.strategy);
    } catch (const ConfigError& e) {
      throw DataError(fmt::format("{}:{}: column 'strategy': {}", file.string(),
                                  csv.line_numbers[i], e.what()));
    }
    r.latency_ms = csv.number(i, 2);
    r.trial = csv.integer(i, 3);
    r.seed = csv.unsigned_integer(i, 4);
    r.drift_m = csv.number(i, 5);
    r.false_commitments = csv.integer(i, 6);
    r.false_starts = csv.integer(i, 7);
    r.jerk = csv.number(i, 8);
    r.completed = csv.integer(i, 9) != 0;
    r.time_s = csv.number(i, 10);
    r.failures = csv.integer(i, 11);
    r.handover_collisions = csv.integer(i, 12);
    r.chunks = csv.integer(i, 13);
    out.push_back(r);
  }
  return out;
}

void write_transitions_report(const std::filesystem::path& dir,
                              std::vector<TransitionTrialResult> trials) {
  // the grid's order: kind, strategy as first seen, latency, trial
  std::vector<std::string> strategies;
  std::vector<double> latencies;
  for (const TransitionTrialResult& r : trials) {
    if (std::find(strategies.begin(), strategies.end(), r.strategy) == strategies.end())
      strategies.push_back(r.strategy);
    if (std::find(latencies.begin(), latencies.end(), r.latency_ms) == latencies.end())
      latencies.push_back(r.latency_ms);
  }
  std::sort(latencies.begin(), latencies.end());
  const auto rank = [&](const std::string& s) {
    return std::find(strategies.begin(), strategies.end(), s) - strategies.begin();
  };
  std::stable_sort(trials.begin(), trials.end(), [&](const auto& a, const auto& b) {
    return std::tuple(kind_rank(a.kind), rank(a.strategy), a.latency_ms, a.trial) <
           std::tuple(kind_rank(b.kind), rank(b.strategy), b.latency_ms, b.trial);
  });
  std::string csv = std::string(kHeader) + "\n";
  std::map<std::tuple<int, std::string, double>, std::vector<TransitionTrialResult>> cells;
  for (const TransitionTrialResult& r : trials) {
    csv += fmt::format("{},{},{:.17g},{},{},{:.17g},{},{},{:.17g},{},{:.17g},{},{},{}\n", r.kind,
                       r.strategy, r.latency_ms, r.trial, r.seed, r.drift_m, r.false_commitments,
                       r.false_starts, r.jerk, r.completed ? 1 : 0, r.time_s, r.failures,
                       r.handover_collisions, r.chunks);
    cells[{kind_rank(r.kind), r.strategy, r.latency_ms}].push_back(r);
  }
  write_file_atomic(dir / "trials.csv", csv);

  const auto values = [&](int kind, const std::string& s, double l, auto field, bool done_only) {
    std::vector<double> v;
    for (const TransitionTrialResult& r : cells[{kind, s, l}]) {
      if (!done_only || r.completed) v.push_back(field(r));
    }
    return v;
  };
  const auto latency_name = [](double l) { return fmt::format("{:g} ms", l); };
  int idle = 0, task = 0;
  for (const auto& r : trials) (r.kind == "idle" ? idle : task)++;
  ReportPage page{
      "Chunk-transition strategies in collaboration",
      fmt::format("{} idle trials at the Mini-Chair pre-hand-over boundary and {} Mini-Chair task "
                  "episodes per the trials.csv; every strategy meets the same seeds and people at "
                  "every latency. Mean (SD) per trial; task time over completed episodes only.",
                  idle, task),
      {"trials.csv"},
      {},
      {}};
  const auto table = [&](int kind, const char* title, auto field, int decimals, bool done_only) {
    ReportTable t{title, {"strategy"}, {}};
    for (double l : latencies) t.header.push_back(latency_name(l));
    for (const std::string& s : strategies) {
      std::vector<std::string> row{s};
      for (double l : latencies)
        row.push_back(mean_sd(values(kind, s, l, field, done_only), decimals));
      t.rows.push_back(std::move(row));
    }
    page.tables.push_back(std::move(t));
  };
  const auto drift = [](const TransitionTrialResult& r) { return r.drift_m; };
  const auto commitments = [](const TransitionTrialResult& r) {
    return static_cast<double>(r.false_commitments);
  };
  const auto starts = [](const TransitionTrialResult& r) {
    return static_cast<double>(r.false_starts);
  };
  const auto jerk_of = [](const TransitionTrialResult& r) { return r.jerk; };
  const auto time_of = [](const TransitionTrialResult& r) { return r.time_s; };
  const auto failures = [](const TransitionTrialResult& r) {
    return static_cast<double>(r.failures);
  };
  const auto collisions = [](const TransitionTrialResult& r) {
    return static_cast<double>(r.handover_collisions);
  };
  const auto calls = [](const TransitionTrialResult& r) {
    return r.time_s > 0.0 ? r.chunks / r.time_s : 0.0;
  };
  if (idle > 0) {
    table(0, "Idle trials: false commitments", commitments, 2, false);
    table(0, "Idle trials: false starts", starts, 2, false);
    table(0, "Idle trials: waiting drift (m)", drift, 3, false);
    table(0, "Idle trials: executed-command jerk (m/s^3)", jerk_of, 1, false);
  }
  if (task > 0) {
    ReportTable done{"Task episodes completed", {"strategy"}, {}};
    for (double l : latencies) done.header.push_back(latency_name(l));
    for (const std::string& s : strategies) {
      std::vector<std::string> row{s};
      for (double l : latencies) {
        const auto& cell = cells[{1, s, l}];
        const auto n = std::count_if(cell.begin(), cell.end(), [](auto& r) { return r.completed; });
        row.push_back(fmt::format("{} of {}", n, cell.size()));
      }
      done.rows.push_back(std::move(row));
    }
    page.tables.push_back(std::move(done));
    table(1, "Task episodes: time to complete (s), completed only", time_of, 1, true);
    table(1, "Task episodes: failures", failures, 2, false);
    table(1, "Task episodes: hand-over collisions", collisions, 2, false);
    table(1, "Task episodes: executed-command jerk (m/s^3)", jerk_of, 1, false);
  }
  table(idle > 0 ? 0 : 1, "Policy calls per executed second", calls, 2, false);

  std::vector<std::string> groups;
  for (double l : latencies) groups.push_back(latency_name(l));
  const auto plot = [&](const char* id, int kind, const char* title, const char* y, auto field,
                        bool done_only) {
    std::vector<BarSeries> series;
    for (const std::string& s : strategies) {
      std::vector<std::vector<double>> per;
      for (double l : latencies) per.push_back(values(kind, s, l, field, done_only));
      series.push_back(bar_series(s, per));
    }
    const std::string file = std::string(id) + ".svg";
    write_file_atomic(dir / file, grouped_bar_svg(id, title, y, groups, series));
    page.figures.push_back({std::string("plot-") + id, file, title});
  };
  if (idle > 0) {
    plot("false_commitments", 0, "False commitments per idle trial", "false commitments",
         commitments, false);
    plot("drift", 0, "Waiting drift per idle trial", "drift (m)", drift, false);
    plot("idle_jerk", 0, "Executed-command jerk, idle trials", "jerk (m/s^3)", jerk_of, false);
  }
  if (task > 0) {
    plot("task_time", 1, "Time to complete the task (completed episodes)", "time (s)", time_of,
         true);
    plot("task_jerk", 1, "Executed-command jerk, task episodes", "jerk (m/s^3)", jerk_of, false);
  }
  write_report_page(dir, page);
}

}  // namespace tandem
