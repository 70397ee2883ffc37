#include "tandem/sim/events.hpp"

namespace tandem::sim {

const char* to_string(EventKind kind) {
  switch (kind) {
    case EventKind::kSignal:
      return "signal";
    case EventKind::kHandover:
      return "handover";
    case EventKind::kStepDone:
      return "step-done";
    case EventKind::kTaskDone:
      return "task-done";
    case EventKind::kFalseStart:
      return "false-start";
    case EventKind::kFalseCommitment:
      return "false-commitment";
    case EventKind::kWrongCommitment:
      return "wrong-commitment";
    case EventKind::kGraspMiss:
      return "grasp-miss";
    case EventKind::kDrop:
      return "drop";
    case EventKind::kReset:
      return "reset";
    case EventKind::kHandoverCollision:
      return "handover-collision";
    case EventKind::kStuck:
      return "stuck";
    case EventKind::kTimeLimit:
      return "time-limit";
  }
  return "unknown";
}

const char* to_string(Severity severity) {
  switch (severity) {
    case Severity::kInfo:
      return "info";
    case Severity::kMistake:
      return "mistake";
    case Severity::kFailure:
      return "failure";
  }
  return "unknown";
}

}  // namespace tandem::sim
