#pragma once
// Outcomes against the person: how episodes with drawn collaborators went, by their parameters
// (people.csv, people.svg and a report page), and the person's columns the studies share.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tandem/core/csv.hpp"
#include "tandem/sim/env.hpp"
#include "tandem/sim/population.hpp"

namespace tandem {

/// One episode with one person.
struct PersonOutcome {
  sim::CollaboratorProfile person;
  std::uint64_t seed = 0;
  sim::EpisodeStats stats;
};

/// The person's CSV columns: "person,hand_height,reach,speed,work_low,work_high,pause_low,
/// pause_high,handover_offset,left_handed".
[[nodiscard]] const char* person_csv_header();
/// A person's cells for person_csv_header(), numbers round-trip exact.
[[nodiscard]] std::string person_csv_cells(const sim::CollaboratorProfile& person);
/// The person in row `row` whose columns start at `first` (as person_csv_cells wrote them);
/// throws DataError naming the file, line and column.
[[nodiscard]] sim::CollaboratorProfile read_person_cells(const CsvRecords& csv, std::size_t row,
                                                         std::size_t first);

/// Episodes and completed episodes with people inside and outside a training range.
struct RangeCompletion {
  int inside = 0;
  int inside_completed = 0;
  int outside = 0;
  int outside_completed = 0;
};

/// Counts `outcomes` by whether `training` covers the person.
[[nodiscard]] RangeCompletion completion_by_range(const std::vector<PersonOutcome>& outcomes,
                                                  const sim::Population& training);

/// Completion over hand height and speed: a point per outcome coloured by completion, the
/// training population's hand height and speed range dashed; `id` becomes the svg's id.
[[nodiscard]] std::string people_svg(const std::string& id, const std::string& title,
                                     const std::vector<PersonOutcome>& outcomes,
                                     const sim::Population& training);

/// Writes into `dir` people.csv (a row per episode: the person's columns, whether `training`
/// covers them, and the outcome), people.svg (people_svg) and summary.md / index.html with
/// completion inside and outside the training range. `title` heads the page.
void write_people_report(const std::filesystem::path& dir, const std::string& title,
                         const std::vector<PersonOutcome>& outcomes,
                         const sim::Population& training);

}  // namespace tandem
