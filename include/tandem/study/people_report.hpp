#pragma once
// Outcomes against the person: how episodes with drawn collaborators went, by their parameters
// (people.csv, people.svg and a report page).

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tandem/sim/env.hpp"
#include "tandem/sim/population.hpp"

namespace tandem {

/// One episode with one person.
struct PersonOutcome {
  sim::CollaboratorProfile person;
  std::uint64_t seed = 0;
  sim::EpisodeStats stats;
};

/// Writes into `dir` people.csv (a row per episode: the person's parameters, whether `training`
/// covers them, and the outcome), people.svg (completion over hand height and speed, the training
/// range dashed) and summary.md / index.html with completion inside and outside the training
/// range. `title` heads the page.
void write_people_report(const std::filesystem::path& dir, const std::string& title,
                         const std::vector<PersonOutcome>& outcomes,
                         const sim::Population& training);

}  // namespace tandem
