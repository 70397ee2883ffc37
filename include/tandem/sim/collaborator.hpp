#pragma once
// The scripted collaborator: a person whose intent and timing are latent and who shows them only
// through hand motion (SPEC §9). A plain-data state machine, so its state can be logged and tested.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "tandem/core/min_jerk.hpp"
#include "tandem/core/random.hpp"
#include "tandem/sim/profile.hpp"

namespace tandem::sim {

/// The person's latent phase (recorded per frame as ground truth).
enum class CollaboratorPhase : int {
  kRest = 0,         ///< hands resting on the table
  kWork = 1,         ///< working over a part (shows which part: the intent)
  kPause = 2,        ///< still working, about to ask: looks the same as kWork
  kReach = 3,        ///< moving a hand out to receive (palm up)
  kAwait = 4,        ///< hand out, palm up, waiting for the robot to bring the item
  kTake = 5,         ///< closing the hand on the item the robot presents
  kRetract = 6,      ///< bringing a hand back
  kPutDown = 7,      ///< putting an item down on the table
  kPickUp = 8,       ///< picking an item up from the table
  kOffer = 9,        ///< moving a held item out to hand it back
  kAwaitGrasp = 10,  ///< holding the item out until the robot has grasped it
  kRelease = 11,     ///< letting go once the robot holds it
  kDone = 12,        ///< finished: hands resting
  kAwaitRobot = 13,  ///< waiting for the robot to finish its step
};

/// Name of a phase, e.g. "await".
[[nodiscard]] const char* to_string(CollaboratorPhase phase);

/// What a person shows with a hand.
enum class HandSignal : int {
  kNone = 0,
  kReady = 1,     ///< hand extended palm up: "give it to me"
  kHandBack = 2,  ///< hand extended holding an item: "take it back"
};

/// Where an item sits relative to the hand holding it (world frame): above an open palm, below a
/// palm-down hand, high above a hand that holds it out sideways.
[[nodiscard]] Eigen::Vector3d held_item_offset(HandSignal signal, const Eigen::Quaterniond& hand);

/// One step of a collaborator's script.
struct ScriptStep {
  enum class Kind {
    kWork,         ///< work at `place` for a drawn duration (shows the intent)
    kRequest,      ///< pause, then hold `hand` out palm up until `object` is in it
    kPutDown,      ///< put the held `object` down so that it rests at `place`
    kHandBack,     ///< pause, pick `object` up and hold it out until the robot takes it
    kPlace,        ///< pause, pick `object` up and put it down to rest at `place`
    kAwaitRobot,   ///< wait until the robot has done `robot_steps` task steps
    kRest,         ///< hands on the table, for good
    kKeepWorking,  ///< hands already at `place`, working there for good (idle trials)
  };
  Kind kind = Kind::kRest;
  int hand = 1;                                     ///< 0 left, 1 right
  int object = -1;                                  ///< object index (request, put down, hand back)
  Eigen::Vector3d place = Eigen::Vector3d::Zero();  ///< where to work, or where the item rests
  int robot_steps = 0;  ///< kAwaitRobot: task steps the robot must have done
};

/// A world as the person perceives it each control step.
struct PersonView {
  double time = 0.0;
  int robot_holding = -1;    ///< object the gripper holds, or -1
  int robot_steps_done = 0;  ///< task steps the robot has completed
  std::vector<Eigen::Vector3d> object_positions;
};

/// The person's hands and what they hold, after one update.
struct HandsState {
  Eigen::Vector3d position[2];
  Eigen::Quaterniond orientation[2];
  int holding[2] = {-1, -1};  ///< object held by each hand, or -1
  HandSignal signal[2] = {HandSignal::kNone, HandSignal::kNone};
};

/// Per-episode values drawn from the profile (logged with the episode).
struct CollaboratorTiming {
  std::vector<double> work;      ///< one per work step (s)
  std::vector<double> pause;     ///< one per request / hand back (s)
  std::vector<double> reaction;  ///< one per take / release (s)
};

/// Executes a script with a profile's timing; all randomness is drawn at reset from the seed.
class Collaborator {
 public:
  /// `rest[h]` is where hand h rests; `zone` is the centre of the hand-over zone (its height and
  /// reach come from the profile).
  Collaborator(CollaboratorProfile profile, std::vector<ScriptStep> script,
               const Eigen::Vector3d rest[2], const Eigen::Vector3d& zone);

  /// Starts the script at time 0; timing is drawn from a generator seeded with `seed`.
  void reset(std::uint64_t seed, const int initially_held[2]);
  /// Advances to `view.time`; returns the hands' poses, holdings and signals.
  const HandsState& update(const PersonView& view);

  /// The latent phase now.
  [[nodiscard]] CollaboratorPhase phase() const { return phase_; }
  /// Index of the script step being executed (script size when finished).
  [[nodiscard]] std::size_t step_index() const { return step_; }
  /// True when the script has finished.
  [[nodiscard]] bool done() const { return step_ >= script_.size(); }
  /// The drawn timing.
  [[nodiscard]] const CollaboratorTiming& timing() const { return timing_; }
  /// Seconds the person has spent with a hand out waiting for the robot.
  [[nodiscard]] double wait_time() const { return wait_time_; }
  /// The position of the receiving hand when extended (the hand-over point).
  [[nodiscard]] Eigen::Vector3d handover_point(int hand) const;
  /// The profile.
  [[nodiscard]] const CollaboratorProfile& profile() const { return profile_; }
  /// This episode's hand height, reach and speed (the profile's, varied per episode).
  [[nodiscard]] double hand_height() const { return hand_height_; }
  [[nodiscard]] double reach() const { return reach_; }
  [[nodiscard]] double speed() const { return speed_; }

 private:
  void enter(CollaboratorPhase phase, double time);
  void move_hand(int hand, const Eigen::Vector3d& to, double time);
  void put_down(int hand, const Eigen::Vector3d& rest, double time);
  void next_step(double time);
  Eigen::Vector3d sway(int hand, double time) const;
  [[nodiscard]] Eigen::Vector3d work_position(int hand) const;

  CollaboratorProfile profile_;
  std::vector<ScriptStep> script_;
  Eigen::Vector3d rest_[2];
  Eigen::Vector3d zone_;
  double draw(const Range& range, std::vector<double>& log);

  CollaboratorTiming timing_;
  Rng rng_{0};
  double sway_phase_[2] = {0.0, 0.0};
  double hand_height_ = 0.0;
  double reach_ = 0.0;
  double speed_ = 0.0;
  Eigen::Vector3d work_place_ = Eigen::Vector3d::Zero();
  bool working_ = false;

  HandsState hands_;
  MinJerkSegment motion_[2];
  std::size_t step_ = 0;
  CollaboratorPhase phase_ = CollaboratorPhase::kRest;
  double phase_start_ = 0.0;
  double phase_duration_ = 0.0;
  double wait_time_ = 0.0;
  double last_time_ = 0.0;
};

}  // namespace tandem::sim
