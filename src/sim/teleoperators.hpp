#pragma once
// The task-specific teleoperators behind make_teleoperator() (private to the simulator).

#include <optional>

#include "tandem/sim/abstract_assembly.hpp"
#include "tandem/sim/mini_chair.hpp"
#include "tandem/sim/teleoperator.hpp"

namespace tandem::sim {

/// One thing a hand-over teleoperator sets out to do from home.
struct TeleopJob {
  TaskStep::Kind kind = TaskStep::Kind::kDeliver;
  int object = -1;
  int hand = 1;                                    ///< the person's hand (deliver, take back)
  Eigen::Vector3d rest = Eigen::Vector3d::Zero();  ///< kPlace: where the item must rest
};

/// Fetches items and holds them at the pre-hand-over pose until the person's hand is out,
/// delivers them, takes items back and puts them in their trays, and places items; the task
/// decides which job comes next.
class HandoverTeleoperator : public Teleoperator {
 public:
  using Teleoperator::Teleoperator;

 protected:
  /// The next job, or nothing yet (called at home whenever the robot is idle).
  virtual std::optional<TeleopJob> next_job(const Observation& o, double now) = 0;
  /// Called when a job is finished.
  virtual void job_done() {}
  /// Common start: the layout, and the idle trial's waiting state.
  void start(const Env& env) override;
  /// True when `hand` is held out palm up / closing on an item / holding an item out sideways.
  [[nodiscard]] bool hand_ready(const Observation& o, int hand) const;
  [[nodiscard]] bool hand_gripping(const Observation& o, int hand) const;
  [[nodiscard]] bool handing_back(const Observation& o, int hand) const;

  TaskLayout layout_;

 private:
  void decide(const Observation& o, double now) override;
  /// Taking `item` out of the person's hand, closing at item + aim_offset.
  [[nodiscard]] std::vector<Waypoint> receive_waypoints(
      const Eigen::Vector3d& item,
      const Eigen::Vector3d& aim_offset = Eigen::Vector3d::Zero()) const;
  /// Where the first grasp of a take-back closes relative to the item: zero, or with chance
  /// takeback_miss_probability above and beside it, on nothing.
  [[nodiscard]] Eigen::Vector3d takeback_aim();

  std::optional<TeleopJob> job_;
};

/// Mini-Chair: fetch the screwdriver and bolts of the part the person works on, deliver them on
/// the ready signal, and take both screwdrivers back.
class MiniChairTeleoperator final : public HandoverTeleoperator {
 public:
  using HandoverTeleoperator::HandoverTeleoperator;

 private:
  void start(const Env& env) override;
  std::optional<TeleopJob> next_job(const Observation& o, double now) override;
  void job_done() override;
  [[nodiscard]] std::optional<int> visible_part(const Observation& o) const;

  std::deque<int> deliveries_;  // items to bring for the part in progress
  std::vector<int> parts_done_;
  int returns_left_ = 2;
};

/// Radio: the steps come in a fixed order; deliveries are fetched ahead, a placement waits until
/// the person rests both hands (their cue for the robot's step), the screwdriver comes back at
/// the end.
class RadioTeleoperator final : public HandoverTeleoperator {
 public:
  using HandoverTeleoperator::HandoverTeleoperator;

 private:
  void start(const Env& env) override;
  std::optional<TeleopJob> next_job(const Observation& o, double now) override;
  void job_done() override { ++step_; }

  std::vector<TaskStep> steps_;
  std::size_t step_ = 0;
};

/// Abstract Assembly: when the person's block lands in slot i, place a block of that colour in
/// the robot's slot i (for purple, the colour with more blocks left, ties at random).
class AbstractAssemblyTeleoperator final : public Teleoperator {
 public:
  using Teleoperator::Teleoperator;

 private:
  void start(const Env& env) override;
  void decide(const Observation& o, double now) override;
  [[nodiscard]] int person_block_in_slot(const Observation& o, int slot) const;

  TaskLayout layout_;
  int slot_ = 0;
  int carrying_ = -1;
  std::vector<int> used_;
  std::vector<Eigen::Vector3d> last_positions_;
};

}  // namespace tandem::sim
