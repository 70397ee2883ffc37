#include "tandem/core/action.hpp"

#include <gtest/gtest.h>

namespace tandem {
namespace {

RobotState state_at(double x, double y, double z) {
  RobotState s;
  s.pose.position = {x, y, z};
  s.pose.orientation = Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5);  // w x y z
  s.gripper = 0.25;
  return s;
}

TEST(RobotState, VectorOrderIsXyzQuaternionXyzwGripper) {
  const StateVector v = state_at(0.1, 0.2, 0.3).vector();
  const std::array<double, 8> expected = {0.1, 0.2, 0.3, 0.5, -0.5, 0.5, 0.5, 0.25};
  for (int i = 0; i < kStateDim; ++i) EXPECT_DOUBLE_EQ(v[i], expected[static_cast<std::size_t>(i)]);
  const RobotState back = RobotState::from_vector(v);
  EXPECT_EQ(back.vector(), v);
}

TEST(RobotState, NonFiniteIsDetected) {
  RobotState s = state_at(0.1, 0.2, 0.3);
  EXPECT_TRUE(s.is_finite());
  s.gripper = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(s.is_finite());
}

TEST(ActionMask, DeltaPositionMaskIsThePi05Layout) {
  const ActionMask mask = ActionMask::delta_position();
  for (int i = 0; i < kStateDim; ++i) EXPECT_EQ(mask.is_delta(i), i < 3) << i;
  EXPECT_TRUE(mask.position_is_delta());
  EXPECT_EQ(mask.describe(), "delta: x y z");
  EXPECT_EQ(ActionMask().describe(), "all absolute");
}

TEST(ActionChunk, DeltaToAbsoluteAddsTheReferenceOnMaskedDimensionsOnly) {
  ActionChunk chunk(2, kStateDim);
  chunk << 0.01, 0.0, -0.02, 0.0, 0.0, 0.0, 1.0, 0.9,  //
      0.02, 0.01, -0.04, 0.0, 0.0, 0.0, 1.0, 0.8;
  const RobotState ref = state_at(0.4, -0.1, 0.3);
  const ActionChunk abs = to_absolute(chunk, ActionMask::delta_position(), ref);
  EXPECT_DOUBLE_EQ(abs(0, kX), 0.41);
  EXPECT_DOUBLE_EQ(abs(1, kY), -0.09);
  EXPECT_DOUBLE_EQ(abs(1, kZ), 0.26);
  EXPECT_DOUBLE_EQ(abs(1, kQw), 1.0);       // absolute: unchanged
  EXPECT_DOUBLE_EQ(abs(1, kGripper), 0.8);  // absolute: unchanged
  EXPECT_TRUE(to_relative(abs, ActionMask::delta_position(), ref).isApprox(chunk, 1e-15));
  const Eigen::Vector3d p = absolute_position(chunk, 1, ActionMask::delta_position(), ref);
  EXPECT_TRUE(p.isApprox(Eigen::Vector3d(0.42, -0.09, 0.26), 1e-15));
}

TEST(ActionChunk, MaskedGripperDeltaUsesTheStateGripper) {
  ActionChunk chunk = ActionChunk::Zero(1, kStateDim);
  chunk(0, kGripper) = -0.1;
  ActionMask mask({false, false, false, false, false, false, false, true});
  EXPECT_DOUBLE_EQ(to_absolute(chunk, mask, state_at(0, 0, 0))(0, kGripper), 0.15);
  EXPECT_FALSE(mask.position_is_delta());
  // an absolute position ignores the reference
  EXPECT_DOUBLE_EQ(absolute_position(chunk, 0, mask, state_at(1, 2, 3)).x(), 0.0);
}

}  // namespace
}  // namespace tandem
