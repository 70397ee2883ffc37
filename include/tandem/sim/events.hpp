#pragma once
// What happened in an episode, labelled from the simulator's ground truth (SPEC §8).

#include <string>

namespace tandem::sim {

/// Kinds of labelled events.
enum class EventKind : int {
  kSignal = 0,              ///< the person signalled (ready to receive, or handing back)
  kHandover = 1,            ///< an item changed hands
  kStepDone = 2,            ///< a task step was completed
  kTaskDone = 3,            ///< every step was completed
  kFalseStart = 4,          ///< the robot left its waiting pose with no signal
  kFalseCommitment = 5,     ///< the robot released an item in the hand-over zone with no signal
  kWrongCommitment = 6,     ///< the robot picked an item the next step does not need
  kGraspMiss = 7,           ///< the gripper closed next to an item without holding it (re-grasp)
  kDrop = 8,                ///< an item ended up somewhere it does not belong
  kReset = 9,               ///< the experimenter put the scene back (after a failure)
  kHandoverCollision = 10,  ///< the robot touched the person's hand during a hand-over
  kStuck = 11,              ///< no progress for a long time
  kTimeLimit = 12,          ///< the task's time limit was reached
};

/// Name of an event kind, e.g. "false-commitment".
[[nodiscard]] const char* to_string(EventKind kind);

/// Mistakes are recovered without a reset; failures need one (SPEC §8).
enum class Severity : int { kInfo = 0, kMistake = 1, kFailure = 2 };

/// Name of a severity: "info", "mistake" or "failure".
[[nodiscard]] const char* to_string(Severity severity);

/// One labelled event.
struct Event {
  double time = 0.0;  ///< simulated seconds since reset
  EventKind kind = EventKind::kSignal;
  Severity severity = Severity::kInfo;
  std::string object;  ///< the item involved, if any
  std::string detail;  ///< human-readable
};

}  // namespace tandem::sim
