#include "tandem/study/false_commitment_study.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/sim/profile.hpp"
#include "tandem/study/local_policy.hpp"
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

IdleTrialResult run_trial(const FalseCommitmentConfig& c, Policy policy, const Basins* basins,
                          IdleTrialResult trial) {
  const bool steer = trial.condition.find("steer") != std::string::npos;
  const bool pull = trial.condition.find("pull") != std::string::npos;
  std::optional<FkSteering> steering;
  if (steer || pull) {
    SteeringConfig sc;
    sc.steer = steer;
    sc.pull = pull;
    sc.particles = c.particles;
    steering.emplace(*basins, sc);
  }
  RolloutConfig rc;
  rc.env.task = "mini-chair";
  rc.env.profile = sim::profile_by_name(c.profile);
  rc.env.idle = true;
  rc.env.time_limit = c.duration_s;
  rc.executor.t_pred = policy.config().window.t_pred;
  rc.executor.t_exec = trial.t_exec;
  rc.executor.speed = c.speed;
  rc.executor.policy_rate_hz = policy.config().window.policy_rate_hz;
  LocalPolicy local(std::move(policy), std::move(steering));
  Rollout rollout(rc, local);
  Rng rng(trial.seed);
  const RolloutEpisode e = rollout.run(trial.seed, rng);
  trial.drift_m = e.stats.path_length;
  trial.false_commitments = e.stats.false_commitments;
  trial.false_starts = e.stats.false_starts;
  return trial;
}

std::string mean_sd(const std::vector<double>& v, const char* format) {
  if (v.empty()) return "-";
  const double sd = v.size() > 1 ? standard_deviation(v, 1) : 0.0;
  return fmt::format(fmt::runtime(format), mean(v), sd);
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
  if (shard_count < 1 || shard_index < 0 || shard_index >= shard_count) {
    throw ConfigError(fmt::format("false-commitments: --shard {}/{} is not i/n with 0 <= i < n",
                                  shard_index, shard_count));
  }
}

std::vector<IdleTrialResult> false_commitment_trials(const FalseCommitmentConfig& c) {
  c.validate();
  std::vector<IdleTrialResult> trials;
  int k = 0;
  for (const std::string& condition : c.conditions) {
    for (int t : c.t_exec) {
      for (int trial = 0; trial < c.trials; ++trial, ++k) {
        if (k % c.shard_count != c.shard_index) continue;
        trials.push_back({condition, t, trial, c.seed + static_cast<std::uint64_t>(trial)});
      }
    }
  }
  return trials;
}

std::vector<IdleTrialResult> run_false_commitment_study(
    const FalseCommitmentConfig& c, const std::function<void(int, int)>& progress) {
  const std::vector<IdleTrialResult> todo = false_commitment_trials(c);
  std::optional<Basins> basins;
  const bool needs_basins = std::any_of(c.conditions.begin(), c.conditions.end(),
                                        [](const auto& n) { return n != "speed"; });
  if (needs_basins) basins.emplace(Basins::load(c.basins));
  std::vector<IdleTrialResult> results(todo.size());
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex mutex;
  std::exception_ptr failure;
  const auto worker = [&] {
    // one policy per thread: the network is not shared between concurrent forwards
    const Policy policy = Policy::load(c.policy);
    for (std::size_t i = next++; i < todo.size(); i = next++) {
      try {
        results[i] = run_trial(c, policy, basins ? &*basins : nullptr, todo[i]);
      } catch (...) {
        std::lock_guard lock(mutex);
        if (!failure) failure = std::current_exception();
        next = todo.size();
      }
      const int d = ++done;
      if (progress) {
        std::lock_guard lock(mutex);
        progress(d, static_cast<int>(todo.size()));
      }
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::min<int>(c.jobs, static_cast<int>(todo.size())); ++j)
    threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  if (failure) std::rethrow_exception(failure);
  return results;
}

const char* trials_csv_header() {
  return "condition,t_exec,trial,seed,drift_m,false_commitments,false_starts";
}

std::vector<IdleTrialResult> read_trials_csv(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw DataError(fmt::format("{}: cannot read (a study's trials.csv)", file.string()));
  std::string line;
  if (!std::getline(in, line) || line != trials_csv_header()) {
    throw DataError(
        fmt::format("{}:1: expected the header \"{}\"", file.string(), trials_csv_header()));
  }
  std::vector<IdleTrialResult> out;
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::stringstream s(line);
    for (std::string cell; std::getline(s, cell, ',');) cells.push_back(cell);
    try {
      if (cells.size() != 7) throw std::invalid_argument("7 columns");
      IdleTrialResult r{cells[0],
                        std::stoi(cells[1]),
                        std::stoi(cells[2]),
                        std::stoull(cells[3]),
                        std::stod(cells[4]),
                        std::stoi(cells[5]),
                        std::stoi(cells[6])};
      if (condition_rank(r.condition) == static_cast<int>(false_commitment_conditions().size()))
        throw std::invalid_argument("a known condition");
      out.push_back(r);
    } catch (const std::exception&) {
      throw DataError(
          fmt::format("{}:{}: expected {} (condition one of speed, speed+pull, "
                      "speed+steer, speed+steer+pull), got \"{}\"",
                      file.string(), number, trials_csv_header(), line));
    }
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
  std::string md = fmt::format(
      "# False commitments in idle trials\n\n{} trials; mean (SD) per trial.\n\n", trials.size());
  std::string html;  // the same tables for index.html
  const auto table = [&](const char* title, auto field, const char* format) {
    md += fmt::format("## {}\n\n| T_a |", title);
    html += fmt::format("<h2>{}</h2>\n<table><tr><th>T_a</th>", title);
    for (const std::string& c : conditions) {
      md += " " + c + " |";
      html += "<th>" + c + "</th>";
    }
    md += "\n|---|";
    html += "</tr>\n";
    for (std::size_t i = 0; i < conditions.size(); ++i) md += "---|";
    md += "\n";
    for (int t : t_exec) {
      md += fmt::format("| {} |", t);
      html += fmt::format("<tr><td>{}</td>", t);
      for (const std::string& c : conditions) {
        const std::string cell = mean_sd(column(c, t, field), format);
        md += " " + cell + " |";
        html += "<td>" + cell + "</td>";
      }
      md += "\n";
      html += "</tr>\n";
    }
    md += "\n";
    html += "</table>\n";
  };
  table("Waiting drift (m)", drift, "{:.3f} ({:.3f})");
  table("False commitments", commitments, "{:.2f} ({:.2f})");
  table("False starts", starts, "{:.2f} ({:.2f})");
  write_file_atomic(dir / "summary.md", md);

  std::vector<std::string> groups;
  for (int t : t_exec) groups.push_back(fmt::format("T_a = {}", t));
  const auto series = [&](auto field) {
    std::vector<BarSeries> out;
    for (const std::string& c : conditions) {
      BarSeries s{c, {}, {}};
      for (int t : t_exec) {
        const std::vector<double> v = column(c, t, field);
        s.mean.push_back(v.empty() ? 0.0 : mean(v));
        s.sd.push_back(v.size() > 1 ? standard_deviation(v, 1) : 0.0);
      }
      out.push_back(std::move(s));
    }
    return out;
  };
  write_file_atomic(dir / "drift.svg", grouped_bar_svg("drift", "Waiting drift per idle trial",
                                                       "drift (m)", groups, series(drift)));
  write_file_atomic(dir / "false_commitments.svg",
                    grouped_bar_svg("false_commitments", "False commitments per idle trial",
                                    "false commitments", groups, series(commitments)));
  write_file_atomic(dir / "index.html", fmt::format(R"(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>tandem: false commitments</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}} table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:2px 8px}}</style>
</head><body>
<h1>False commitments in idle trials</h1>
<p>{} idle trials at the Mini-Chair pre-hand-over boundary (robot holding the screwdriver, collaborator idle). Per-trial data: <a href="trials.csv">trials.csv</a>; tables: <a href="summary.md">summary.md</a>.</p>
{}
<figure><img id="plot-drift" src="drift.svg" alt="waiting drift per condition and T_a"></figure>
<figure><img id="plot-false-commitments" src="false_commitments.svg" alt="false commitments per condition and T_a"></figure>
</body></html>
)",
                                                    trials.size(), html));
}

}  // namespace tandem
