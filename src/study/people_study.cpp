#include "tandem/study/people_study.hpp"

#include <fmt/format.h>

#include <cmath>
#include <map>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/study/people_report.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

void PeopleStudyConfig::validate() const {
  if (policies.empty()) throw ConfigError("people: --policy needs at least one run");
  if (!labels.empty() && labels.size() != policies.size()) {
    throw ConfigError(fmt::format("people: --labels has {} names for {} policies", labels.size(),
                                  policies.size()));
  }
  (void)parse_condition(condition, speed);
  require_at_least("people", "episodes", episodes, 1);
  require_at_least("people", "t-exec", t_exec, 1);
  require_at_least("people", "duration", duration_s, 0);
  require_at_least("people", "latency-ms", latency_ms, 0);
  if (population.empty()) throw ConfigError("people: --population is empty (e.g. new-inside)");
  (void)sim::population_by_name(population);  // throws for an unknown name or a bad file
  shard.validate("people");
}

namespace {

std::string rollouts_header() {
  return fmt::format(
      "policy,task,episode,seed,{},inside_training_range,progress,success,total_s,mistakes,"
      "failures,handover_collisions,false_commitments",
      person_csv_header());
}

std::string label_of(const PeopleStudyConfig& c, std::size_t i) {
  if (!c.labels.empty()) return c.labels[i];
  const std::filesystem::path& p = c.policies[i];
  return (p.has_filename() ? p.filename() : p.parent_path().filename()).string();
}

std::string p_value(double p) { return std::isnan(p) ? "-" : fmt::format("{:.3f}", p); }

}  // namespace

std::vector<PeopleRollout> run_people_study(const PeopleStudyConfig& c,
                                            const std::function<void(int, int)>& progress) {
  c.validate();
  const sim::Population training = sim::population_by_name("demonstrators");
  std::vector<PeopleRollout> rows;
  std::vector<TrialSpec> specs;
  std::string task;
  std::size_t unit = 0;
  for (std::size_t i = 0; i < c.policies.size(); ++i) {
    const PolicyIdentity id = policy_identity(c.policies[i]);
    if (!task.empty() && id.task != task) {
      throw ConfigError(fmt::format("people: {} was trained on {}, the first policy on {}",
                                    c.policies[i].string(), id.task, task));
    }
    task = id.task;
    for (int k = 0; k < c.episodes; ++k) {
      if (!c.shard.contains(unit++)) continue;
      PeopleRollout r;
      r.policy = label_of(c, i);
      r.task = id.task;
      r.episode = k;
      r.seed = c.seed + static_cast<std::uint64_t>(k);
      r.person = trial_person(c.profile, c.population, k, c.seed);
      r.inside = training.covers(r.person);
      specs.push_back(task_trial(c.policies[i], id.task, r.person, c.duration_s, c.t_exec,
                                 parse_condition(c.condition, c.speed), c.particles, r.seed));
      rows.push_back(std::move(r));
    }
  }
  run_trials(
      specs, {c.basins, c.jobs, c.latency_ms / 1000.0},
      [&](std::size_t i, const RolloutEpisode& e) { rows[i].stats = e.stats; }, progress);
  return rows;
}

void write_people_study_report(const std::filesystem::path& dir,
                               const std::vector<PeopleRollout>& rollouts) {
  std::string csv = rollouts_header() + "\n";
  std::vector<std::string> order;  // policies in the order of the rows
  std::map<std::string, std::map<int, const PeopleRollout*>> cells;
  for (const PeopleRollout& r : rollouts) {
    const sim::EpisodeStats& s = r.stats;
    csv +=
        fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{}\n", r.policy, r.task, r.episode, r.seed,
                    person_csv_cells(r.person), r.inside ? 1 : 0, s.progress, s.success ? 1 : 0,
                    s.duration, s.mistakes, s.failures, s.handover_collisions, s.false_commitments);
    if (!cells.contains(r.policy)) order.push_back(r.policy);
    cells[r.policy][r.episode] = &r;
  }
  write_file_atomic(dir / "rollouts.csv", csv);

  ReportTable table{
      "Per policy: completion with its 95 % Wilson interval, mean (SD) per rollout, and p against "
      "the first policy on the same people (exact McNemar for completion, paired t-tests)",
      {"policy", "rollouts", "completed", "95 % interval", "inside / outside completed",
       "progress (%)", "mistakes", "failures", "hand-over collisions", "p completion", "p progress",
       "p collisions"},
      {}};
  std::vector<std::string> groups;
  std::vector<std::vector<double>> completion, collisions, failures;
  std::vector<ReportFigure> figures = {
      {"plot-completion", "completion.svg",
       "Completed rollouts per policy (%; the 95 % intervals are in the table)"},
      {"plot-errors", "errors.svg", "Hand-over collisions and failures per rollout"}};
  const std::map<int, const PeopleRollout*>* first = cells.empty() ? nullptr : &cells[order[0]];
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::map<int, const PeopleRollout*>& cell = cells[order[i]];
    std::vector<double> done, progress, mistakes, fails, hits;
    int ok = 0, inside = 0, inside_ok = 0;
    std::vector<PersonOutcome> outcomes;
    // pairs with the first policy: the same episode, so the same person and seed
    std::vector<double> first_progress, first_hits, paired_progress, paired_hits;
    int b = 0, c = 0;
    for (const auto& [episode, r] : cell) {
      const sim::EpisodeStats& s = r->stats;
      ok += s.success ? 1 : 0;
      inside += r->inside ? 1 : 0;
      inside_ok += r->inside && s.success ? 1 : 0;
      done.push_back(s.success ? 100.0 : 0.0);
      progress.push_back(100.0 * s.progress);
      mistakes.push_back(s.mistakes);
      fails.push_back(s.failures);
      hits.push_back(s.handover_collisions);
      outcomes.push_back({r->person, r->seed, s});
      const auto pair = first->find(episode);
      if (i > 0 && pair != first->end()) {
        const sim::EpisodeStats& f = pair->second->stats;
        b += f.success && !s.success ? 1 : 0;
        c += !f.success && s.success ? 1 : 0;
        first_progress.push_back(100.0 * f.progress);
        paired_progress.push_back(100.0 * s.progress);
        first_hits.push_back(f.handover_collisions);
        paired_hits.push_back(s.handover_collisions);
      }
    }
    const int n = static_cast<int>(cell.size());
    const ProportionInterval ci = wilson_interval(ok, n);
    const auto t_p = [](const std::vector<double>& a, const std::vector<double>& x) {
      return a.size() >= 2 ? p_value(paired_t_test(x, a).p) : std::string("-");
    };
    table.rows.push_back(
        {order[i], std::to_string(n), fmt::format("{} of {}", ok, n),
         fmt::format("{:.0f}-{:.0f} %", 100.0 * ci.low, 100.0 * ci.high),
         fmt::format("{} of {} / {} of {}", inside_ok, inside, ok - inside_ok, n - inside),
         mean_sd(progress, 1), mean_sd(mistakes, 2), mean_sd(fails, 2), mean_sd(hits, 2),
         i == 0 ? "-" : p_value(mcnemar_exact_p(b, c)),
         i == 0 ? "-" : t_p(first_progress, paired_progress),
         i == 0 ? "-" : t_p(first_hits, paired_hits)});
    groups.push_back(order[i]);
    completion.push_back(done);
    collisions.push_back(hits);
    failures.push_back(fails);
    const std::string file = fmt::format("people-{}.svg", i);
    write_file_atomic(dir / file, people_svg(fmt::format("people-{}", i),
                                             fmt::format("{}: completion by the person", order[i]),
                                             outcomes, sim::population_by_name("demonstrators")));
    figures.push_back(
        {fmt::format("plot-people-{}", i), file,
         fmt::format("{}: each rollout's person by hand height and speed", order[i])});
  }
  // a share has no useful SD bar (it would reach past 100 %): its interval is in the table
  BarSeries completed = bar_series("completed", completion);
  completed.sd.clear();
  write_file_atomic(dir / "completion.svg", grouped_bar_svg("completion", "Completed rollouts",
                                                            "completed (%)", groups, {completed}));
  write_file_atomic(
      dir / "errors.svg",
      grouped_bar_svg(
          "errors", "Hand-over collisions and failures per rollout", "count", groups,
          {bar_series("hand-over collisions", collisions), bar_series("failures", failures)}));
  const std::string task = rollouts.empty() ? "" : rollouts.front().task;
  write_report_page(
      dir, {"People",
            fmt::format("{} {} rollouts; rollout k of every policy meets the same new person k "
                        "(and seed), so policies are compared in pairs. Inside: the person lies "
                        "in the demonstrators' range on every axis.",
                        rollouts.size(), task),
            {"rollouts.csv"},
            {table},
            figures});
}

std::vector<PeopleRollout> read_people_rollouts(const std::filesystem::path& file) {
  const CsvRecords csv = read_csv_records(file, split_csv_line(rollouts_header()));
  std::vector<PeopleRollout> rows;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    PeopleRollout r;
    r.policy = csv.text(i, 0);
    r.task = csv.text(i, 1);
    r.episode = csv.integer(i, 2);
    r.seed = csv.unsigned_integer(i, 3);
    r.person = read_person_cells(csv, i, 4);
    r.inside = csv.integer(i, 14) != 0;
    r.stats.progress = csv.number(i, 15);
    r.stats.success = csv.integer(i, 16) != 0;
    r.stats.duration = csv.number(i, 17);
    r.stats.mistakes = csv.integer(i, 18);
    r.stats.failures = csv.integer(i, 19);
    r.stats.handover_collisions = csv.integer(i, 20);
    r.stats.false_commitments = csv.integer(i, 21);
    rows.push_back(std::move(r));
  }
  return rows;
}

}  // namespace tandem
