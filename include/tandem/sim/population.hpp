#pragma once
// Collaborator populations: documented distributions of people, drawn per episode, so policies are
// trained on many demonstrators and evaluated on people nobody recorded (docs/simulator.md).

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tandem/core/random.hpp"
#include "tandem/sim/profile.hpp"

namespace tandem::sim {

/// The values one parameter takes in a population: disjoint closed intervals, drawn uniformly
/// over their total length (two bands describe "outside a range on either side").
struct Bands {
  std::vector<Range> bands;

  /// One value; a population of zero-width bands picks one of them uniformly.
  [[nodiscard]] double draw(Rng& rng) const;
  /// True when `value` lies in one of the bands.
  [[nodiscard]] bool contains(double value) const;
};

/// A population of simulated people. Each person's work and pause times are ranges around the
/// drawn means (work 0.7-1.3 x, pause 0.3-1.7 x the mean, the spreads of the demonstration
/// profiles); hand height, reach and speed still vary per episode as a profile's do.
struct Population {
  std::string name;
  Bands hand_height;         ///< m above the table
  Bands reach;               ///< m toward the robot (the hand-over point's y)
  Bands speed;               ///< mean hand speed of a reach (m/s)
  Bands work;                ///< mean time working on a step before asking (s)
  Bands pause;               ///< mean idle pause before the hand goes out (s)
  Bands handover_offset;     ///< sideways shift of the hand-over point (m)
  double left_handed = 0.0;  ///< fraction of people who ask with the other hand

  /// Throws ConfigError naming the population and the parameter: no band, a reversed or
  /// non-finite band, overlapping bands, a fraction outside [0, 1], or values the scripted
  /// teleoperator is not known to serve (every such parameter with its served range).
  void validate() const;
  /// Person `index` of the population for `seed`: reproducible, and different for every
  /// population name, seed and index. Named "<population>-<seed>-<index>".
  [[nodiscard]] CollaboratorProfile person(int index, std::uint64_t seed) const;
  /// True when every parameter of `person` lies in this population's bands (work and pause by
  /// the middle of their ranges, handedness not counted).
  [[nodiscard]] bool covers(const CollaboratorProfile& person) const;
  /// The population as YAML (what load_population reads back).
  [[nodiscard]] std::string to_yaml() const;
};

/// The ranges the scripted teleoperator is tested to serve (tests/sim/teleoperator_test.cpp);
/// Population::validate refuses a population that leaves them.
[[nodiscard]] const Population& teleoperator_envelope();

/// The built-in populations: `demonstrators` (the span of train-1..3, to record training data),
/// `new-inside` (the same ranges, other people: evaluation inside the training range) and
/// `new-outside` (every parameter outside that span, on either side).
[[nodiscard]] const std::vector<Population>& builtin_populations();

/// A built-in population by name, or a population file (YAML) when `name_or_path` ends in .yaml
/// or .yml, validated either way; throws ConfigError listing the built-in names or naming what
/// is invalid, DataError for a malformed file.
[[nodiscard]] Population population_by_name(const std::string& name_or_path);

/// Reads a population file: `name`, and for each parameter a band `[low, high]` or a list of
/// bands; `handover_offset` (default [0, 0]) and `left_handed` (default 0) may be left out.
[[nodiscard]] Population load_population(const std::filesystem::path& path);

}  // namespace tandem::sim
