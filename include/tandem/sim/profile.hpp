#pragma once
// Collaborator profiles: how a simulated person moves and how long they take (SPEC §9).

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace tandem {
class Rng;
}  // namespace tandem

namespace tandem::sim {

/// A closed interval [low, high] a per-episode value is drawn from uniformly.
struct Range {
  double low = 0.0;
  double high = 0.0;
};

/// A value drawn uniformly from `range` (one draw from `rng`).
[[nodiscard]] double draw_uniform(const Range& range, Rng& rng);

/// One simulated person. Every timing is drawn per episode from its range, so the moment a person
/// signals cannot be predicted from what the robot sees: that is what creates action leakage.
struct CollaboratorProfile {
  std::string name;
  double hand_height = 0.14;     ///< height of the extended hand above the table (m)
  double reach = 0.10;           ///< y of the extended hand: how far toward the robot (m)
  double speed = 0.35;           ///< mean hand speed of a reach (m/s)
  Range work{3.0, 6.0};          ///< working on a step before asking for the next item (s)
  Range pause{0.5, 3.0};         ///< idle pause before the hand goes out (s)
  Range reaction{0.2, 0.6};      ///< grasping an item the robot presents / releasing (s)
  double sway = 0.004;           ///< amplitude of small natural hand motion (m)
  bool left_handed = false;      ///< asks with the other hand: every step's left and right swap
  double handover_offset = 0.0;  ///< sideways (x) shift of where the hand is held out (m)
};

/// The profile's parameters as a JSON object (stored with every recorded demonstration).
[[nodiscard]] std::string profile_json(const CollaboratorProfile& profile);
/// The profile a demonstration was recorded with: its `collaborator` parameters (profile_json)
/// when present, else the named profile. Throws DataError naming `where` for malformed JSON.
[[nodiscard]] CollaboratorProfile recorded_profile(const std::string& name,
                                                   const std::string& collaborator_json,
                                                   const std::string& where);

/// The demonstration profiles: train-1, train-2, train-3.
[[nodiscard]] const std::vector<CollaboratorProfile>& training_profiles();
/// The evaluation profiles, with other hand heights and speeds: held-out-1, held-out-2.
[[nodiscard]] const std::vector<CollaboratorProfile>& held_out_profiles();
/// A simulated study participant: every value drawn uniformly between the held-out profiles'
/// (ranges: between their lows and between their highs), so participants are neither the
/// demonstrators nor the two fixed evaluation people. Named "participant-<index>".
[[nodiscard]] CollaboratorProfile draw_participant(int index, std::uint64_t seed);
/// The profile called `name`; throws ConfigError listing the known names otherwise.
[[nodiscard]] const CollaboratorProfile& profile_by_name(const std::string& name);
/// Profiles from a comma-separated list of names and the groups `train` and `held-out`;
/// throws ConfigError for an unknown name or an empty list.
[[nodiscard]] std::vector<CollaboratorProfile> resolve_profiles(const std::string& list);

}  // namespace tandem::sim
