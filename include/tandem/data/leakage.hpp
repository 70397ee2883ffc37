#pragma once
// Action leakage in demonstrations (SPEC §9): training windows whose observation shows the robot
// waiting while their action chunk already contains the motion that followed the person's signal.

#include <cstdint>
#include <map>
#include <utility>
#include <vector>

namespace tandem {

/// Counts of waiting windows and of those whose chunk leaves the waiting phase.
struct LeakageCount {
  int waiting_windows = 0;  ///< windows whose observation frame is in the waiting phase
  int leaking_windows = 0;  ///< of those, windows whose chunk reaches a non-waiting frame
  /// leaking / waiting (0 when nothing waits).
  [[nodiscard]] double fraction() const {
    return waiting_windows == 0 ? 0.0 : static_cast<double>(leaking_windows) / waiting_windows;
  }
  LeakageCount& operator+=(const LeakageCount& other);
};

/// Windows start every `stride` frames (2: 20 Hz recordings at 10 Hz) and their chunk covers
/// frames i, i + stride, ..., i + (t_pred - 1) stride, past the end repeating the last frame (as
/// the training windows do). A window waits when robot_phase[i] is one of `waiting_codes`, and
/// leaks when its chunk reaches a frame whose phase is not.
[[nodiscard]] LeakageCount action_leakage(const std::vector<std::int32_t>& robot_phase,
                                          const std::vector<std::int32_t>& waiting_codes,
                                          int stride, int t_pred);

/// A waiting phase and the phase that ends it: (from, to), `to` = kEpisodeEnd when the episode
/// ends while waiting.
using PhaseTransition = std::pair<std::int32_t, std::int32_t>;

/// `to` of a waiting stretch that the episode's end cuts off.
inline constexpr std::int32_t kEpisodeEnd = -1;

/// action_leakage split by transition: each waiting window counts under the transition that ends
/// its waiting stretch (the first non-waiting phase after it), whether or not its chunk reaches it.
[[nodiscard]] std::map<PhaseTransition, LeakageCount> action_leakage_by_transition(
    const std::vector<std::int32_t>& robot_phase, const std::vector<std::int32_t>& waiting_codes,
    int stride, int t_pred);

}  // namespace tandem
