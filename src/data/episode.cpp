#include "tandem/data/episode.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

void EpisodeRecord::validate() const {
  const std::size_t n = size();
  const auto check = [n](std::size_t got, const std::string& key) {
    if (got != n) {
      throw DataError(fmt::format("episode: '{}' has {} frames, the timestamps {}", key, got, n));
    }
  };
  for (const auto& [key, m] : obs) check(static_cast<std::size_t>(m.rows()), "obs/" + key);
  for (const auto& [key, series] : images) check(series.frames(), "obs/" + key);
  for (const auto& [key, m] : info) check(static_cast<std::size_t>(m.rows()), "info/" + key);
  check(static_cast<std::size_t>(actions.rows()), "actions");
  check(phase.size(), "phase");
  check(robot_phase.size(), "robot_phase");
}

}  // namespace tandem
