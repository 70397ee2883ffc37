#include "tandem/control/safety_filter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

SafetyLimits limits() {
  SafetyLimits l;
  l.workspace_min = {0.2, -0.4, 0.05};
  l.workspace_max = {0.7, 0.4, 0.6};
  l.max_step_m = 0.02;
  l.max_gripper_step = 0.1;
  return l;
}

RobotState start() {
  RobotState s;
  s.pose.position = {0.4, 0.0, 0.3};
  s.gripper = 0.5;
  return s;
}

TEST(SafetyFilter, InBoundsSmallStepsPassUnchanged) {
  SafetyFilter f(limits());
  f.reset(start());
  StateVector target = start().vector();
  target.head<3>() += Eigen::Vector3d(0.01, -0.005, 0.002);
  target[kGripper] = 0.45;
  const FilteredCommand out = f.filter(target);
  EXPECT_TRUE(out.events.empty());
  EXPECT_EQ(out.command, target);
}

TEST(SafetyFilter, HandWorkedClampAndLimits) {
  SafetyFilter f(limits());
  f.reset(start());
  StateVector target = start().vector();
  target.head<3>() << 0.4, 0.0, 0.9;  // 0.6 m up: clamped to z = 0.6, then 2 cm step
  target.segment<4>(kQx) << 0.0, 0.0, 0.0, 2.0;
  target[kGripper] = 1.7;  // range -> 1.0, rate -> 0.6
  const FilteredCommand out = f.filter(target);
  EXPECT_NEAR(out.command[kZ], 0.32, 1e-15);
  EXPECT_DOUBLE_EQ(out.command[kQw], 1.0);
  EXPECT_DOUBLE_EQ(out.command[kGripper], 0.6);
  ASSERT_EQ(out.events.size(), 3u);
  EXPECT_EQ(out.events[0].kind, SafetyEventKind::kWorkspaceClamp);
  EXPECT_EQ(out.events[1].kind, SafetyEventKind::kStepLimit);
  EXPECT_EQ(out.events[2].kind, SafetyEventKind::kGripperLimit);
}

TEST(SafetyFilter, NonFiniteHoldsTheLastSafeCommand) {
  SafetyFilter f(limits());
  f.reset(start());
  StateVector target = start().vector();
  target[kX] += 0.01;
  const StateVector safe = f.filter(target).command;
  target[kY] = std::numeric_limits<double>::infinity();
  const FilteredCommand held = f.filter(target);
  EXPECT_EQ(held.command, safe);
  ASSERT_EQ(held.events.size(), 1u);
  EXPECT_EQ(held.events[0].kind, SafetyEventKind::kNonFiniteAction);
  EXPECT_STREQ(to_string(held.events[0].kind), "non-finite-action");
}

TEST(SafetyFilter, DegenerateQuaternionKeepsTheLastOrientation) {
  SafetyFilter f(limits());
  RobotState s = start();
  s.pose.orientation = Eigen::Quaterniond(0.0, 1.0, 0.0, 0.0);
  f.reset(s);
  StateVector target = s.vector();
  target.segment<4>(kQx).setZero();
  const FilteredCommand out = f.filter(target);
  EXPECT_DOUBLE_EQ(out.command[kQx], 1.0);
  EXPECT_EQ(out.events.at(0).kind, SafetyEventKind::kDegenerateOrientation);
}

TEST(SafetyFilter, RefusesToStartFromAnUnsafeState) {
  SafetyFilter f(limits());
  RobotState s = start();
  s.pose.position.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(f.reset(s), SafetyError);
  s.pose.position.x() = 0.9;
  EXPECT_THROW(f.reset(s), SafetyError);
  EXPECT_THROW((void)f.filter(start().vector()), SafetyError);  // never reset
  SafetyLimits bad = limits();
  bad.max_step_m = 0.0;
  EXPECT_THROW(SafetyFilter{bad}, ConfigError);
}

TEST(SafetyFilter, AFailedResetLeavesNothingToEmit) {
  SafetyFilter f(limits());
  f.reset(start());
  RobotState bad = start();
  bad.pose.orientation.coeffs().setZero();
  EXPECT_THROW(f.reset(bad), SafetyError);
  EXPECT_FALSE(f.started());
  EXPECT_THROW((void)f.filter(start().vector()), SafetyError);
  EXPECT_THROW((void)f.hold(SafetyEventKind::kNonFiniteAction, ""), SafetyError);
  f.reset(start());
  EXPECT_EQ(f.last_command(), start().vector());
}

TEST(SafetyFilter, HugeFiniteQuaternionsAreNormalisedNotZeroed) {
  SafetyFilter f(limits());
  RobotState s = start();
  s.pose.orientation.coeffs() << 1e200, 0.0, 0.0, 1e200;  // x y z w
  f.reset(s);
  EXPECT_NEAR(f.last_command()[kQx], std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(f.last_command()[kQw], std::sqrt(0.5), 1e-15);
}

TEST(SafetyFilter, HugeFiniteTargetQuaternionsAreNormalisedNotZeroed) {
  SafetyFilter f(limits());
  RobotState s = start();
  s.pose.orientation.coeffs() << 0.5, 0.5, 0.5, 0.5;  // the huge target's orientation
  f.reset(s);
  constexpr double kHuge = std::numeric_limits<double>::max();
  StateVector target = s.vector();
  target.segment<4>(kQx) << kHuge, kHuge, kHuge, kHuge;  // its norm overflows to Inf
  const FilteredCommand c = f.filter(target);
  for (int i = kQx; i <= kQw; ++i) EXPECT_DOUBLE_EQ(c.command[i], 0.5) << i;
  EXPECT_TRUE(c.events.empty());
}

TEST(SafetyFilter, RotationIsLimitedPerCommandAlongTheShorterArc) {
  SafetyFilter f(limits());  // max_rotation_rad 0.5, starting at the identity
  f.reset(start());
  const auto about_z = [](double angle) {  // [qx qy qz qw] of a rotation about z
    return Eigen::Vector4d(0.0, 0.0, std::sin(angle / 2), std::cos(angle / 2));
  };
  StateVector target = start().vector();
  target.segment<4>(kQx) = about_z(std::numbers::pi / 2);  // a 90 degree wrist turn in one tick
  const FilteredCommand turned = f.filter(target);
  EXPECT_LT((turned.command.segment<4>(kQx) - about_z(0.5)).cwiseAbs().maxCoeff(), 1e-12);
  ASSERT_EQ(turned.events.size(), 1u);
  EXPECT_EQ(turned.events[0].kind, SafetyEventKind::kRotationLimit);
  // -q is the same orientation as q: no rotation, nothing to limit
  target.segment<4>(kQx) = -about_z(0.5);
  EXPECT_TRUE(f.filter(target).events.empty());
  // 170 degrees written with the "long" sign: the shorter arc is 170 degrees the same way round,
  // so the filter turns 0.5 rad further along it, not back through 190 degrees
  target.segment<4>(kQx) = -about_z(0.5 + 170.0 * std::numbers::pi / 180.0);
  const Eigen::Vector4d q = f.filter(target).command.segment<4>(kQx);
  EXPECT_LT(
      std::min((q - about_z(1.0)).cwiseAbs().maxCoeff(), (q + about_z(1.0)).cwiseAbs().maxCoeff()),
      1e-12)
      << q.transpose();
}

TEST(SafetyFilter, RejectsBoxesThatCouldOverflow) {
  SafetyLimits huge = limits();
  huge.workspace_min = Eigen::Vector3d::Constant(-1e308);
  huge.workspace_max = Eigen::Vector3d::Constant(1e308);
  EXPECT_THROW(SafetyFilter{huge}, ConfigError);
}

// Property: whatever arrives, what leaves is finite, in the box and within the rate limits.
TEST(SafetyFilter, PropertyNothingUnsafeEverLeaves) {
  const SafetyLimits l = limits();
  SafetyFilter f(l);
  f.reset(start());
  Rng rng(2024);
  const double specials[] = {std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity(),
                             1e300,
                             -1e300,
                             0.0};
  StateVector previous = f.last_command();
  int held = 0;
  for (int i = 0; i < 100000; ++i) {
    StateVector target;
    for (int d = 0; d < kStateDim; ++d) {
      const double u = rng.uniform();
      if (u < 0.03) {
        target[d] = specials[rng.below(6)];
      } else if (u < 0.3) {
        target[d] = 5.0 * rng.normal();  // far outside
      } else {
        target[d] = previous[d] + 0.03 * rng.normal();
      }
    }
    const FilteredCommand out = f.filter(target);
    const StateVector& c = out.command;
    ASSERT_TRUE(c.allFinite()) << i;
    ASSERT_TRUE((c.head<3>().array() >= l.workspace_min.array()).all()) << i;
    ASSERT_TRUE((c.head<3>().array() <= l.workspace_max.array()).all()) << i;
    ASSERT_LE((c.head<3>() - previous.head<3>()).norm(), l.max_step_m * (1 + 1e-12)) << i;
    ASSERT_GE(c[kGripper], 0.0);
    ASSERT_LE(c[kGripper], 1.0);
    ASSERT_LE(std::abs(c[kGripper] - previous[kGripper]), l.max_gripper_step * (1 + 1e-12));
    ASSERT_NEAR(c.segment<4>(kQx).norm(), 1.0, 1e-12);
    if (!target.allFinite()) {
      ASSERT_EQ(c, previous);
      ++held;
    }
    previous = c;
  }
  EXPECT_GT(held, 10000);  // the special values were exercised
}

}  // namespace
}  // namespace tandem
