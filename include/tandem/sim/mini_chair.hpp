#pragma once
// Mini-Chair (paper Sec. 4): the person attaches the seat and the back to the chair base; the
// robot reads which part the person works on, hands over the matching screwdriver and bolts, and
// takes both screwdrivers back at the end.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "tandem/sim/collaborator.hpp"
#include "tandem/sim/scene.hpp"

namespace tandem::sim::mini_chair {

/// Where things are (metres, table top at z = 0; the robot works on the -y side).
struct Layout {
  Eigen::Vector3d robot_home{0.0, -0.15, 0.25};  ///< the robot's home pose (tcp)
  Eigen::Vector3d wait_pose{0.0, -0.04, 0.20};   ///< pre-hand-over pose, holding the item
  Eigen::Vector3d zone{0.0, 0.10, 0.15};         ///< centre of the hand-over zone
  Eigen::Vector3d hand_rest[2] = {{-0.18, 0.42, 0.03}, {0.18, 0.42, 0.03}};
  Eigen::Vector3d mount[2] = {{-0.10, 0.30, 0.0}, {0.10, 0.30, 0.0}};  ///< seat, back
  Eigen::Vector3d tool_put_down[2] = {{-0.27, 0.30, 0.012}, {0.27, 0.30, 0.012}};
};

/// The layout in use.
[[nodiscard]] const Layout& layout();

/// Object indices in the scene, in this order.
enum Object : int { kSeatScrewdriver = 0, kBackScrewdriver, kSeatBolts, kBackBolts, kObjectCount };

/// Parts, in the order of Layout::mount.
enum Part : int { kSeat = 0, kBack = 1 };

/// Name of a part, "seat" or "back".
[[nodiscard]] const char* part_name(int part);

/// The screwdriver and the bolts a part needs.
[[nodiscard]] int screwdriver_for(int part);
[[nodiscard]] int bolts_for(int part);

/// The scene: table, chair base with seat and back mounts, screwdrivers and bolts in trays.
[[nodiscard]] SceneSpec scene(int image_width, int image_height);

/// One thing the robot must get done, in order.
struct TaskStep {
  enum class Kind { kDeliver, kTakeBack };
  Kind kind;
  int object;
  int hand;  ///< the person's hand that receives or hands back
};

/// The task's steps for the latent order (seat first or back first): screwdriver and bolts for
/// the first part, the same for the second, then both screwdrivers back.
[[nodiscard]] std::vector<TaskStep> steps(bool seat_first);

/// The person's script for the same order.
[[nodiscard]] std::vector<ScriptStep> script(bool seat_first);

/// Time limit of the task (paper: 6 minutes).
inline constexpr double kTimeLimit = 360.0;

}  // namespace tandem::sim::mini_chair
