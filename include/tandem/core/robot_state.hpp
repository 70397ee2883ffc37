#pragma once
// End-effector pose and the 8-D proprioceptive robot state (SPEC §2).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tandem {

/// Number of entries of a state or action vector: x y z qx qy qz qw g.
inline constexpr int kStateDim = 8;

/// Index of each entry of a state or action vector.
enum StateIndex : int { kX = 0, kY, kZ, kQx, kQy, kQz, kQw, kGripper };

/// A state or action as one vector in the order of StateIndex.
using StateVector = Eigen::Matrix<double, kStateDim, 1>;

/// End-effector pose in the robot base frame (metres, unit quaternion).
struct EePose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
};

/// Proprioception: end-effector pose and gripper opening in [0, 1] (0 closed).
struct RobotState {
  EePose pose;
  double gripper = 1.0;

  /// The state as [x y z qx qy qz qw g].
  [[nodiscard]] StateVector vector() const;
  /// The state from [x y z qx qy qz qw g]; the quaternion is taken as given (not normalised).
  [[nodiscard]] static RobotState from_vector(const StateVector& v);
  /// True when every entry is finite.
  [[nodiscard]] bool is_finite() const;
};

}  // namespace tandem
