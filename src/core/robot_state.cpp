#include "tandem/core/robot_state.hpp"

namespace tandem {

StateVector RobotState::vector() const {
  StateVector v;
  v << pose.position, pose.orientation.x(), pose.orientation.y(), pose.orientation.z(),
      pose.orientation.w(), gripper;
  return v;
}

RobotState RobotState::from_vector(const StateVector& v) {
  RobotState s;
  s.pose.position = v.head<3>();
  s.pose.orientation = Eigen::Quaterniond(v[kQw], v[kQx], v[kQy], v[kQz]);
  s.gripper = v[kGripper];
  return s;
}

bool RobotState::is_finite() const { return vector().allFinite(); }

}  // namespace tandem
