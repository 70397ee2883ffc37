#include "tandem/study/user_study.hpp"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

namespace {

const char* const kSessionsHeader =
    "participant,profile,session,configuration,seed,time_s,progress,mistakes,failures,"
    "handover_collisions,false_starts";

std::string configuration_name(int t_exec, const std::string& condition) {
  return fmt::format("T_a={} {}", t_exec, condition);
}

}  // namespace

void UserStudyConfig::validate() const {
  if (t_exec.size() != 2 || conditions.size() != 2) {
    throw ConfigError(fmt::format(
        "user-study: --t-exec and --conditions need two values each (A and B), got {} and {}",
        t_exec.size(), conditions.size()));
  }
  for (int t : t_exec)
    if (t < 1) throw ConfigError(fmt::format("user-study: T_a must be >= 1, got {}", t));
  for (const std::string& c : conditions) (void)parse_condition(c, speed);
  if (configuration_name(t_exec[0], conditions[0]) == configuration_name(t_exec[1], conditions[1]))
    throw ConfigError("user-study: configurations A and B are the same");
  if (participants < 2) {
    throw ConfigError(fmt::format(
        "user-study: --participants must be >= 2 (paired t-tests), got {}", participants));
  }
  if (!(practice > 0.0 && practice <= 1.0))
    throw ConfigError(fmt::format("user-study: --practice must be in (0, 1], got {}", practice));
  require_at_least("user-study", "duration", duration_s, 0);
  if (profile != "drawn") (void)sim::profile_by_name(profile);
  require_at_least("user-study", "latency-ms", latency_ms, 0);
  shard.validate("user-study");
}

std::vector<UserSession> run_user_study(const UserStudyConfig& c,
                                        const std::function<void(int, int)>& progress) {
  c.validate();
  const std::string task = policy_identity(c.policy).task;
  std::vector<UserSession> rows;
  std::vector<TrialSpec> specs;
  for (int p = 0; p < c.participants; ++p) {
    if (!c.shard.contains(static_cast<std::size_t>(p))) continue;
    const sim::CollaboratorProfile person = !c.population.empty() || c.profile != "drawn"
                                                ? trial_person(c.profile, c.population, p, c.seed)
                                                : sim::draw_participant(p, c.seed);
    for (int session = 0; session < 2; ++session) {
      const int which = (p % 2 == 0) == (session == 0) ? 0 : 1;  // A first for even p
      UserSession r;
      r.participant = p;
      r.profile = person.name;
      r.session = session;
      r.configuration = configuration_name(c.t_exec[which], c.conditions[which]);
      r.seed = c.seed + 1000 * static_cast<std::uint64_t>(p) + static_cast<std::uint64_t>(session);
      rows.push_back(r);
      sim::CollaboratorProfile practised = person;
      if (session == 1) {
        for (sim::Range* range : {&practised.work, &practised.pause}) {
          range->low *= c.practice;
          range->high *= c.practice;
        }
      }
      specs.push_back(task_trial(c.policy, task, practised, c.duration_s, c.t_exec[which],
                                 parse_condition(c.conditions[which], c.speed), c.particles,
                                 r.seed));
    }
  }
  run_trials(
      specs, {c.basins, c.jobs, c.latency_ms / 1000.0},
      [&](std::size_t i, const RolloutEpisode& e) { rows[i].stats = e.stats; }, progress);
  return rows;
}

void write_user_study_report(const std::filesystem::path& dir,
                             const std::vector<UserSession>& sessions) {
  std::string csv = std::string(kSessionsHeader) + "\n";
  std::vector<std::string> configurations;
  std::map<int, std::map<std::string, const UserSession*>> by_participant;
  for (const UserSession& s : sessions) {
    const sim::EpisodeStats& e = s.stats;
    csv += fmt::format("{},{},{},{},{},{},{},{},{},{},{}\n", s.participant, s.profile, s.session,
                       s.configuration, s.seed, e.duration, e.progress, e.mistakes, e.failures,
                       e.handover_collisions, e.false_starts);
    if (std::find(configurations.begin(), configurations.end(), s.configuration) ==
        configurations.end())
      configurations.push_back(s.configuration);
    by_participant[s.participant][s.configuration] = &s;
  }
  if (configurations.size() != 2)
    throw DataError(
        fmt::format("user study: expected 2 configurations, got {}", configurations.size()));
  for (const auto& [p, mine] : by_participant) {
    if (mine.size() != 2)
      throw DataError(fmt::format("user study: participant {} lacks a configuration", p));
  }
  write_file_atomic(dir / "sessions.csv", csv);
  struct Measure {
    const char* name;
    double (*get)(const sim::EpisodeStats&);
    int decimals;
  };
  const Measure measures[] = {
      {"time on task (s)", [](const sim::EpisodeStats& s) { return s.duration; }, 1},
      {"progress (%)", [](const sim::EpisodeStats& s) { return 100.0 * s.progress; }, 1},
      {"mistakes", [](const sim::EpisodeStats& s) { return double(s.mistakes); }, 2},
      {"failures", [](const sim::EpisodeStats& s) { return double(s.failures); }, 2},
      {"hand-over collisions",
       [](const sim::EpisodeStats& s) { return double(s.handover_collisions); }, 2},
      {"false starts", [](const sim::EpisodeStats& s) { return double(s.false_starts); }, 2},
  };
  const auto values = [&](const std::string& configuration, const Measure& m) {
    std::vector<double> v;
    for (const auto& [p, mine] : by_participant) v.push_back(m.get(mine.at(configuration)->stats));
    return v;
  };
  const std::string& a = configurations[0];
  const std::string& b = configurations[1];
  ReportTable table{"Per participant, mean (SD), with paired t-tests (A - B)",
                    {"measure", "A: " + a, "B: " + b, "t", "df", "p"},
                    {}};
  for (const Measure& m : measures) {
    const std::vector<double> va = values(a, m), vb = values(b, m);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    // a shard may hold a single participant: no test, "-"
    const PairedTTest t = va.size() >= 2 ? paired_t_test(va, vb) : PairedTTest{nan, 0, nan};
    const auto number = [](double x, const char* f) {
      return std::isnan(x) ? std::string("-") : fmt::format(fmt::runtime(f), x);
    };
    table.rows.push_back({m.name, mean_sd(va, m.decimals), mean_sd(vb, m.decimals),
                          number(t.t, "{:.3f}"), std::to_string(t.df), number(t.p, "{:.4g}")});
  }
  // a session stopped by the time limit is censored, not done at the limit: time over completed
  // sessions alone, and the censoring-aware Kaplan-Meier median and log-rank test
  const auto survival = [&](const std::string& configuration) {
    std::vector<SurvivalTime> v;
    for (const auto& [p, mine] : by_participant) {
      const sim::EpisodeStats& e = mine.at(configuration)->stats;
      v.push_back({e.duration, e.progress >= 1.0});
    }
    return v;
  };
  ReportTable censored{
      "Time to complete the task, censored at the time limit",
      {"configuration", "completed", "time over completed (s)", "Kaplan-Meier median (s)"},
      {}};
  for (const std::string& configuration : configurations) {
    const std::vector<SurvivalTime> v = survival(configuration);
    std::vector<double> done;
    for (const SurvivalTime& t : v) {
      if (t.event) done.push_back(t.time);
    }
    const double km = kaplan_meier(v).median();
    censored.rows.push_back({configuration, fmt::format("{} of {}", done.size(), v.size()),
                             mean_sd(done, 1),
                             std::isnan(km) ? std::string("-") : fmt::format("{:.1f}", km)});
  }
  const LogRankTest rank = log_rank_test(survival(a), survival(b));
  censored.rows.push_back({"log-rank A vs B", fmt::format("chi2 {:.3f}", rank.chi2),
                           fmt::format("p {:.4g}", rank.p), ""});
  write_report_page(
      dir, {"Simulated user study",
            fmt::format("{} simulated participants, each with both configurations in "
                        "counterbalanced order (A first for even participants).",
                        by_participant.size()),
            {"sessions.csv"},
            {table, censored},
            {{"plot-time", "time.svg", "Time on task per configuration"},
             {"plot-events", "events.svg", "Mistakes, failures and hand-over collisions"}}});
  std::vector<BarSeries> time_series;
  std::vector<BarSeries> event_series;
  for (const std::string& configuration : configurations) {
    time_series.push_back(bar_series(configuration, {values(configuration, measures[0])}));
    event_series.push_back(bar_series(
        configuration, {values(configuration, measures[2]), values(configuration, measures[3]),
                        values(configuration, measures[4])}));
  }
  write_file_atomic(dir / "time.svg", grouped_bar_svg("time", "Time on task", "time (s)",
                                                      {"time on task"}, time_series));
  write_file_atomic(
      dir / "events.svg",
      grouped_bar_svg("events", "Errors per session", "count",
                      {"mistakes", "failures", "hand-over collisions"}, event_series));
}

std::vector<UserSession> read_user_sessions(const std::filesystem::path& file) {
  const CsvRecords csv = read_csv_records(file, split_csv_line(kSessionsHeader));
  std::vector<UserSession> rows;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    UserSession r{csv.integer(i, 0),          csv.text(i, 1),
                  csv.integer(i, 2),          csv.text(i, 3),
                  csv.unsigned_integer(i, 4), {}};
    r.stats.duration = csv.number(i, 5);
    r.stats.progress = csv.number(i, 6);
    r.stats.mistakes = csv.integer(i, 7);
    r.stats.failures = csv.integer(i, 8);
    r.stats.handover_collisions = csv.integer(i, 9);
    r.stats.false_starts = csv.integer(i, 10);
    rows.push_back(std::move(r));
  }
  return rows;
}

}  // namespace tandem
