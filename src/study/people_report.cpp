#include "tandem/study/people_report.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "tandem/core/atomic_file.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

namespace {

// the span of a parameter's bands: the dashed rectangle of the training range
sim::Range span(const sim::Bands& b) {
  sim::Range r{b.bands.front().low, b.bands.front().high};
  for (const sim::Range& band : b.bands) {
    r.low = std::min(r.low, band.low);
    r.high = std::max(r.high, band.high);
  }
  return r;
}

}  // namespace

const char* person_csv_header() {
  return "person,hand_height,reach,speed,work_low,work_high,pause_low,pause_high,handover_offset,"
         "left_handed";
}

std::string person_csv_cells(const sim::CollaboratorProfile& p) {
  return fmt::format("{},{},{},{},{},{},{},{},{},{}", p.name, p.hand_height, p.reach, p.speed,
                     p.work.low, p.work.high, p.pause.low, p.pause.high, p.handover_offset,
                     p.left_handed ? 1 : 0);
}

sim::CollaboratorProfile read_person_cells(const CsvRecords& csv, std::size_t row,
                                           std::size_t first) {
  sim::CollaboratorProfile p;
  p.name = csv.text(row, first);
  p.hand_height = csv.number(row, first + 1);
  p.reach = csv.number(row, first + 2);
  p.speed = csv.number(row, first + 3);
  p.work = {csv.number(row, first + 4), csv.number(row, first + 5)};
  p.pause = {csv.number(row, first + 6), csv.number(row, first + 7)};
  p.handover_offset = csv.number(row, first + 8);
  p.left_handed = csv.integer(row, first + 9) != 0;
  return p;
}

RangeCompletion completion_by_range(const std::vector<PersonOutcome>& outcomes,
                                    const sim::Population& training) {
  RangeCompletion c;
  for (const PersonOutcome& o : outcomes) {
    const bool covered = training.covers(o.person);
    (covered ? c.inside : c.outside) += 1;
    if (o.stats.success) (covered ? c.inside_completed : c.outside_completed) += 1;
  }
  return c;
}

std::string people_svg(const std::string& id, const std::string& title,
                       const std::vector<PersonOutcome>& outcomes,
                       const sim::Population& training) {
  ScatterSeries completed{"completed", {}, {}};
  ScatterSeries not_completed{"not completed", {}, {}};
  for (const PersonOutcome& o : outcomes) {
    ScatterSeries& series = o.stats.success ? completed : not_completed;
    series.x.push_back(o.person.hand_height);
    series.y.push_back(o.person.speed);
  }
  const sim::Range height = span(training.hand_height);
  const sim::Range speed = span(training.speed);
  return scatter_plot_svg(id, title, "hand height (m)", "hand speed (m/s)",
                          {completed, not_completed},
                          {{fmt::format("training range ({})", training.name), height.low,
                            height.high, speed.low, speed.high}});
}

void write_people_report(const std::filesystem::path& dir, const std::string& title,
                         const std::vector<PersonOutcome>& outcomes,
                         const sim::Population& training) {
  std::string csv = fmt::format(
      "episode,seed,{},inside_training_range,progress,success,mistakes,failures,"
      "handover_collisions,false_commitments\n",
      person_csv_header());
  ReportTable table{"Episodes",
                    {"episode", "person", "hand height (m)", "speed (m/s)", "left-handed", "inside",
                     "progress", "mistakes", "failures", "hand-over collisions", "completed"},
                    {}};
  for (std::size_t i = 0; i < outcomes.size(); ++i) {
    const PersonOutcome& o = outcomes[i];
    const sim::CollaboratorProfile& p = o.person;
    const bool covered = training.covers(p);
    csv += fmt::format("{},{},{},{},{},{},{},{},{},{}\n", i, o.seed, person_csv_cells(p),
                       covered ? 1 : 0, o.stats.progress, o.stats.success ? 1 : 0, o.stats.mistakes,
                       o.stats.failures, o.stats.handover_collisions, o.stats.false_commitments);
    table.rows.push_back({std::to_string(i), p.name, fmt::format("{:.3f}", p.hand_height),
                          fmt::format("{:.3f}", p.speed), p.left_handed ? "yes" : "no",
                          covered ? "yes" : "no", fmt::format("{:.2f}", o.stats.progress),
                          std::to_string(o.stats.mistakes), std::to_string(o.stats.failures),
                          std::to_string(o.stats.handover_collisions),
                          o.stats.success ? "yes" : "no"});
  }
  write_file_atomic(dir / "people.csv", csv);
  write_file_atomic(dir / "people.svg",
                    people_svg("people", "Completed episodes by the person's hand height and speed",
                               outcomes, training));
  const auto share = [](int ok, int n) {
    return n == 0 ? std::string("-") : fmt::format("{} of {}", ok, n);
  };
  const RangeCompletion counts = completion_by_range(outcomes, training);
  ReportPage page;
  page.title = title;
  page.intro = fmt::format(
      "Each episode drew a new person. Inside means every parameter (hand height, reach, speed, "
      "work and pause times, hand-over offset) lies in the training population '{}'.",
      training.name);
  page.csv_files = {"people.csv"};
  page.tables = {{"Completion by range",
                  {"people", "completed"},
                  {{"inside the training range", share(counts.inside_completed, counts.inside)},
                   {"outside it", share(counts.outside_completed, counts.outside)}}},
                 table};
  page.figures = {{"people-plot", "people.svg",
                   "Each episode's person by hand height and speed, coloured by whether the "
                   "episode was completed; dashed: the training range"}};
  write_report_page(dir, page);
}

}  // namespace tandem
