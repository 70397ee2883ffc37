#include "tandem/study/jerk_study.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/metrics/jerk.hpp"
#include "tandem/metrics/kde.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

void JerkStudyConfig::validate() const {
  if (t_exec.empty()) throw ConfigError("jerk: --t-exec needs at least one T_a");
  for (int t : t_exec)
    if (t < 1) throw ConfigError(fmt::format("jerk: T_a must be >= 1, got {}", t));
  (void)parse_condition(condition, speed);
  require_at_least("jerk", "handovers", handovers, 1);
  if (!(duration_s > 0.0))
    throw ConfigError(fmt::format("jerk: --duration must be positive, got {}", duration_s));
  require_at_least("jerk", "latency-ms", latency_ms, 0);
  shard.validate("jerk");
}

namespace {

const char* const kHandoversHeader =
    "t_exec,handover,seed,delivered,duration_s,samples,median,mean,p90,executed_samples,"
    "executed_median,executed_p90";
const char* const kSamplesHeader = "t_exec,handover,t,jerk";

// one of a hand-over's two sample series (time or jerk; measured or executed)
using Series = std::vector<double> HandoverJerk::*;

// ||jerk|| of a position series into (time, jerk); nothing when it is too short for a third
// derivative
void magnitudes(const Eigen::MatrixXd& positions, const Eigen::VectorXd& t,
                std::vector<double>& time, std::vector<double>& magnitude) {
  if (positions.rows() < 7) return;
  const JerkSeries j = jerk(positions, t);
  time.assign(j.timestamps.data(), j.timestamps.data() + j.timestamps.size());
  magnitude.assign(j.magnitude.data(), j.magnitude.data() + j.magnitude.size());
}

}  // namespace

std::vector<HandoverJerk> run_jerk_study(const JerkStudyConfig& c,
                                         const std::function<void(int, int)>& progress) {
  c.validate();
  std::vector<HandoverJerk> results;
  std::vector<TrialSpec> specs;
  std::size_t unit = 0;
  for (int t : c.t_exec) {
    for (int k = 0; k < c.handovers; ++k) {
      if (!c.shard.contains(unit++)) continue;
      HandoverJerk r;
      r.t_exec = t;
      r.handover = k;
      r.seed = c.seed + static_cast<std::uint64_t>(k);
      results.push_back(r);
      TrialSpec s =
          task_trial(c.policy, "mini-chair", trial_person(c.profile, c.population, k, c.seed),
                     c.duration_s, t, parse_condition(c.condition, c.speed), c.particles, r.seed);
      s.stop_after_steps = 1;  // the first delivery: the screwdriver hand-over
      s.align = c.align;
      specs.push_back(std::move(s));
    }
  }
  run_trials(
      specs, {c.basins, c.jobs, c.latency_ms / 1000.0},
      [&](std::size_t i, const RolloutEpisode& e) {
        HandoverJerk& r = results[i];
        r.delivered = e.stats.steps_done >= 1;
        r.duration_s = e.stats.duration;
        const FrameMatrix& p = e.record.obs.at("eef_pos");
        const Eigen::VectorXd t =
            Eigen::Map<const Eigen::VectorXd>(e.record.timestamps.data(), p.rows());
        magnitudes(p.cast<double>(), t, r.time, r.jerk);
        magnitudes(e.executed_positions(), e.executed_times(), r.executed_time, r.executed_jerk);
      },
      progress);
  return results;
}

void write_jerk_report(const std::filesystem::path& dir, const std::vector<HandoverJerk>& results) {
  std::string handovers = std::string(kHandoversHeader) + "\n";
  std::string samples = std::string(kSamplesHeader) + "\n";
  std::string executed = std::string(kSamplesHeader) + "\n";
  std::map<int, std::vector<double>> by_t;
  std::map<int, std::vector<double>> executed_by_t;
  std::map<int, std::vector<double>> durations;
  std::map<int, int> delivered;
  const auto stat = [](const std::vector<double>& v, auto f) {
    return v.empty() ? std::string() : fmt::format("{:.6g}", f(v));
  };
  const auto p90 = [](const std::vector<double>& v) { return percentile(v, 90.0); };
  const auto med = [](const std::vector<double>& v) { return median(v); };
  const auto avg = [](const std::vector<double>& v) { return mean(v); };
  for (const HandoverJerk& r : results) {
    handovers += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{}\n", r.t_exec, r.handover, r.seed,
                             r.delivered ? 1 : 0, r.duration_s, r.jerk.size(), stat(r.jerk, med),
                             stat(r.jerk, avg), stat(r.jerk, p90), r.executed_jerk.size(),
                             stat(r.executed_jerk, med), stat(r.executed_jerk, p90));
    // each sample into its CSV and its T_a's pool
    const auto add = [&r](std::string& csv, std::map<int, std::vector<double>>& pools, Series time,
                          Series jerk) {
      for (std::size_t i = 0; i < (r.*jerk).size(); ++i)
        csv += fmt::format("{},{},{},{}\n", r.t_exec, r.handover, (r.*time)[i], (r.*jerk)[i]);
      auto& pool = pools[r.t_exec];
      pool.insert(pool.end(), (r.*jerk).begin(), (r.*jerk).end());
    };
    add(samples, by_t, &HandoverJerk::time, &HandoverJerk::jerk);
    add(executed, executed_by_t, &HandoverJerk::executed_time, &HandoverJerk::executed_jerk);
    durations[r.t_exec].push_back(r.duration_s);
    delivered[r.t_exec] += r.delivered ? 1 : 0;
  }
  write_file_atomic(dir / "handovers.csv", handovers);
  write_file_atomic(dir / "jerk.csv", samples);
  write_file_atomic(dir / "executed_jerk.csv", executed);

  ReportPage page{
      "Jerk per execution horizon",
      fmt::format("{} Mini-Chair hand-overs (each from the episode start to the first "
                  "delivery); per-timestep jerk of the tool centre point as measured, and of "
                  "the executed commands (the executor's targets, before the arm's tracker).",
                  results.size()),
      {"handovers.csv", "jerk.csv", "executed_jerk.csv"},
      {{"Per-timestep jerk of the tool centre point (m/s^3)",
        {"T_a", "hand-overs", "delivered", "samples", "median", "mean", "p90", "time (s)"},
        {}},
       {"Jerk of the executed commands (m/s^3)", {"T_a", "samples", "median", "mean", "p90"}, {}}},
      {{"plot-jerk-box", "jerk_box.svg", "Per-timestep jerk per T_a (box plot)"},
       {"plot-jerk-kde", "jerk_kde.svg", "Density of per-timestep jerk per T_a"},
       {"plot-executed-jerk-box", "executed_jerk_box.svg",
        "Jerk of the executed commands per T_a (box plot)"}}};
  const auto cell = [](const std::vector<double>& v, auto f) {
    return v.empty() ? std::string("-") : fmt::format("{:.3f}", f(v));
  };
  std::vector<BoxGroup> boxes;
  std::vector<BoxGroup> executed_boxes;
  std::vector<LineSeries> curves;
  std::vector<double> pooled;
  for (const auto& [t, v] : by_t) pooled.insert(pooled.end(), v.begin(), v.end());
  const double x_max = pooled.empty() ? 1.0 : percentile(pooled, 99.0);
  for (const auto& [t, v] : by_t) {
    const std::string name = fmt::format("T_a = {}", t);
    const std::vector<double>& c = executed_by_t[t];
    page.tables[0].rows.push_back({std::to_string(t), std::to_string(durations[t].size()),
                                   std::to_string(delivered[t]), std::to_string(v.size()),
                                   cell(v, med), cell(v, avg), cell(v, p90),
                                   mean_sd(durations[t], 1)});
    page.tables[1].rows.push_back(
        {std::to_string(t), std::to_string(c.size()), cell(c, med), cell(c, avg), cell(c, p90)});
    if (!c.empty()) executed_boxes.push_back(box_group(name, c));
    if (v.empty()) continue;
    boxes.push_back(box_group(name, v));
    if (v.size() > 1 && standard_deviation(v, 1) > 0.0) {
      const GaussianKde kde(v);
      LineSeries s{name, {}, {}};
      for (int i = 0; i <= 200; ++i) s.x.push_back(x_max * i / 200.0);
      s.y = kde.evaluate(s.x);
      curves.push_back(std::move(s));
    }
  }
  write_report_page(dir, page);
  write_file_atomic(dir / "jerk_box.svg",
                    box_plot_svg("jerk_box", "Per-timestep jerk", "jerk (m/s^3)", boxes));
  write_file_atomic(dir / "jerk_kde.svg",
                    line_plot_svg("jerk_kde", "Jerk density (Gaussian KDE, Scott)", "jerk (m/s^3)",
                                  "density", curves));
  write_file_atomic(dir / "executed_jerk_box.svg",
                    box_plot_svg("executed_jerk_box", "Jerk of the executed commands",
                                 "jerk (m/s^3)", executed_boxes));
}

std::vector<HandoverJerk> read_jerk_results(const std::filesystem::path& dir) {
  const CsvRecords rows = read_csv_records(dir / "handovers.csv", split_csv_line(kHandoversHeader));
  std::vector<HandoverJerk> results;
  std::map<std::pair<int, int>, std::size_t> index;
  for (std::size_t i = 0; i < rows.rows.size(); ++i) {
    HandoverJerk r;
    r.t_exec = rows.integer(i, 0);
    r.handover = rows.integer(i, 1);
    r.seed = rows.unsigned_integer(i, 2);
    r.delivered = rows.integer(i, 3) != 0;
    r.duration_s = rows.number(i, 4);
    if (!index.emplace(std::pair(r.t_exec, r.handover), results.size()).second) {
      throw DataError(fmt::format("{}:{}: hand-over {} at T_a {} appears twice", rows.source,
                                  rows.line_numbers[i], r.handover, r.t_exec));
    }
    results.push_back(std::move(r));
  }
  const auto read_samples = [&](const char* name, Series time, Series jerk) {
    const CsvRecords samples = read_csv_records(dir / name, split_csv_line(kSamplesHeader));
    for (std::size_t i = 0; i < samples.rows.size(); ++i) {
      const auto at = index.find({samples.integer(i, 0), samples.integer(i, 1)});
      if (at == index.end()) {
        throw DataError(fmt::format("{}:{}: no such hand-over in handovers.csv", samples.source,
                                    samples.line_numbers[i]));
      }
      (results[at->second].*time).push_back(samples.number(i, 2));
      (results[at->second].*jerk).push_back(samples.number(i, 3));
    }
  };
  read_samples("jerk.csv", &HandoverJerk::time, &HandoverJerk::jerk);
  read_samples("executed_jerk.csv", &HandoverJerk::executed_time, &HandoverJerk::executed_jerk);
  for (std::size_t i = 0; i < results.size(); ++i) {
    const HandoverJerk& r = results[i];
    const std::size_t counted[] = {r.jerk.size(), r.executed_jerk.size()};
    const std::size_t columns[] = {5, 9};
    for (int k = 0; k < 2; ++k) {
      const int expected = rows.integer(i, columns[k]);
      if (static_cast<int>(counted[k]) != expected) {
        throw DataError(
            fmt::format("{}: hand-over {} at T_a {} has {} samples in {}, handovers.csv:{} says {}",
                        dir.string(), r.handover, r.t_exec, counted[k],
                        k == 0 ? "jerk.csv" : "executed_jerk.csv", rows.line_numbers[i], expected));
      }
    }
  }
  return results;
}

}  // namespace tandem
