#pragma once
// The task-specific teleoperators behind make_teleoperator() (private to the simulator).

#include <optional>

#include "tandem/sim/abstract_assembly.hpp"
#include "tandem/sim/mini_chair.hpp"
#include "tandem/sim/teleoperator.hpp"

namespace tandem::sim {

/// Mini-Chair: fetch the screwdriver and bolts of the part the person works on, wait at the
/// pre-hand-over pose, deliver on the ready signal, and take both screwdrivers back.
class MiniChairTeleoperator final : public Teleoperator {
 public:
  using Teleoperator::Teleoperator;

 private:
  void start(const Env& env) override;
  void decide(const Observation& o, double now) override;
  void start_fetch(int object, double now);
  [[nodiscard]] std::vector<Waypoint> receive_waypoints(const Eigen::Vector3d& item) const;
  [[nodiscard]] std::optional<int> visible_part(const Observation& o) const;
  [[nodiscard]] bool hand_ready(const Observation& o, int hand) const;
  [[nodiscard]] bool hand_gripping(const Observation& o, int hand) const;
  [[nodiscard]] bool handing_back(const Observation& o, int hand) const;

  TaskLayout layout_;
  std::deque<int> deliveries_;  // items to bring for the part in progress
  std::vector<int> parts_done_;
  int carrying_ = -1;
  int receiving_ = -1;
  int returns_left_ = 2;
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
