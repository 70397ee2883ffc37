#pragma once
// The scripted teleoperator (the expert that records demonstrations): reacts to
// what it sees after a human-like delay, moves in minimum-jerk segments with small noise, stays
// still at waiting poses, fetches proactively once the intent is visible, and sometimes recovers
// from a missed grasp (SPEC §9).

#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tandem/core/min_jerk.hpp"
#include "tandem/core/random.hpp"
#include "tandem/sim/env.hpp"

namespace tandem::sim {

/// Teleoperator settings.
struct TeleoperatorConfig {
  Range reaction{0.3, 0.8};       ///< delay between seeing a signal and acting on it (s)
  double speed = 0.25;            ///< mean speed of a minimum-jerk segment (m/s)
  double noise = 0.003;           ///< standard deviation of via-point noise (m)
  double miss_probability = 0.2;  ///< chance per episode that the first grasp misses
  /// Chance per pick of an item to hand over that the grasp misses unnoticed: the empty gripper
  /// is carried to the waiting pose before it goes back for the item (recovery demonstrations).
  double unnoticed_miss_probability = 0.0;
  /// Chance per take-back that the first grasp closes on nothing, above and beside the tool the
  /// person holds out; the teleoperator sees the empty fingers, opens and grasps again.
  double takeback_miss_probability = 0.0;
};

/// What the teleoperator is doing (recorded per frame as robot_phase).
enum class TeleopPhase : int {
  kHome = 0,     ///< at home, watching for intent or a hand-back
  kFetch = 1,    ///< picking an item from its tray
  kCarry = 2,    ///< bringing it to the pre-hand-over pose
  kWait = 3,     ///< holding still at the pre-hand-over pose until the person asks
  kDeliver = 4,  ///< moving the item into the person's hand and letting go
  kRetreat = 5,  ///< going back home
  kReceive = 6,  ///< taking an item the person hands back
  kReturn = 7,   ///< putting it back in its tray
  kDone = 8,     ///< all steps done
  kPlace = 9,    ///< putting an item down where it belongs
};

/// Name of a teleoperator phase, e.g. "wait".
[[nodiscard]] const char* to_string(TeleopPhase phase);

/// A scripted expert that drives Env from observations only (never from the latent truth). The
/// motion machinery is shared; each task decides what to do next.
class Teleoperator {
 public:
  explicit Teleoperator(const TeleoperatorConfig& config = {});
  virtual ~Teleoperator() = default;

  /// Starts an episode; its randomness is drawn from `seed`.
  void reset(std::uint64_t seed, const Observation& first, const Env& env);
  /// The absolute target for the next step.
  [[nodiscard]] StateVector act(const Observation& observation);
  /// What it is doing now.
  [[nodiscard]] TeleopPhase phase() const { return phase_; }

 protected:
  struct Waypoint {
    Eigen::Vector3d position;
    double gripper;  ///< commanded opening once the waypoint is reached
    double dwell;    ///< s to stay after reaching it
    bool noisy;      ///< add via-point noise (not for grasp and release points)
  };

  /// Task-specific start of an episode.
  virtual void start(const Env& env) = 0;
  /// Task-specific choice of what to do, called whenever the last plan is finished.
  virtual void decide(const Observation& o, double now) = 0;

  /// Replaces the plan with `waypoints`, starting now.
  void plan(std::vector<Waypoint> waypoints, double now);
  /// Picking `object` from its tray spot (the first pick of some episodes misses; with
  /// `may_go_unnoticed`, a pick may also miss unnoticed, which sets miss_unnoticed_).
  [[nodiscard]] std::vector<Waypoint> fetch_waypoints(int object, bool may_go_unnoticed = false);
  /// After a missed grasp: open, then fetch_waypoints(object) again.
  [[nodiscard]] std::vector<Waypoint> regrasp_waypoints(int object);
  /// Putting the held item down to rest at `rest` (its centre), then lifting.
  [[nodiscard]] std::vector<Waypoint> place_waypoints(const Eigen::Vector3d& rest) const;
  /// True once `seen` has held for a human-like reaction time (false while waiting).
  bool react(bool seen, double now);
  /// True when `object` is between the fingers.
  [[nodiscard]] bool holding(const Observation& o, int object) const;

  TeleoperatorConfig config_;
  Rng rng_{0};
  std::vector<Eigen::Vector2d> homes_;  ///< tray spots of the objects
  std::vector<double> half_heights_;
  std::vector<double> half_lengths_;  ///< along x, the way a missed grasp slips
  TeleopPhase phase_ = TeleopPhase::kHome;
  Eigen::Vector3d command_ = Eigen::Vector3d::Zero();
  bool miss_next_grasp_ = false;
  bool miss_unnoticed_ = false;  ///< the last pick missed and the miss is not noticed yet

 private:
  bool moving(double now);
  [[nodiscard]] Eigen::Vector3d noise();

  std::deque<Waypoint> waypoints_;
  MinJerkSegment segment_;
  double segment_gripper_ = 1.0;
  double dwell_until_ = -1.0;
  bool segment_active_ = false;
  double gripper_ = 1.0;
  double react_at_ = -1.0;  // when a seen condition will be acted on
};

/// The teleoperator for `task` (mini-chair, abstract-assembly); throws ConfigError otherwise.
[[nodiscard]] std::unique_ptr<Teleoperator> make_teleoperator(
    const std::string& task, const TeleoperatorConfig& config = {});

}  // namespace tandem::sim
