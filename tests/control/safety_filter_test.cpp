#include "tandem/control/safety_filter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

// 10 Hz commands: 0.2 m/s is 2 cm, 5 rad/s 0.5 rad and 1/s 0.1 of the gripper per command
constexpr double kPeriod = 0.1;

SafetyLimits limits() {
  SafetyLimits l;
  l.workspace_min = {0.2, -0.4, 0.05};
  l.workspace_max = {0.7, 0.4, 0.6};
  l.max_linear_speed_m_s = 0.2;
  l.max_angular_speed_rad_s = 5.0;
  l.max_gripper_speed_per_s = 1.0;
  return l;
}

RobotState start() {
  RobotState s;
  s.pose.position = {0.4, 0.0, 0.3};
  s.gripper = 0.5;
  return s;
}

TEST(SafetyFilter, InBoundsSmallStepsPassUnchanged) {
  SafetyFilter f(limits(), kPeriod);
  f.reset(start());
  StateVector target = start().vector();
  target.head<3>() += Eigen::Vector3d(0.01, -0.005, 0.002);
  target[kGripper] = 0.45;
  const FilteredCommand out = f.filter(target);
  EXPECT_TRUE(out.events.empty());
  EXPECT_EQ(out.command, target);
}

TEST(SafetyFilter, HandWorkedClampAndLimits) {
  SafetyFilter f(limits(), kPeriod);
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
  SafetyFilter f(limits(), kPeriod);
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
  SafetyFilter f(limits(), kPeriod);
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
  SafetyFilter f(limits(), kPeriod);
  RobotState s = start();
  s.pose.position.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(f.reset(s), SafetyError);
  s.pose.position.x() = 0.9;
  EXPECT_THROW(f.reset(s), SafetyError);
  EXPECT_THROW((void)f.filter(start().vector()), SafetyError);  // never reset
  SafetyLimits bad = limits();
  bad.max_linear_speed_m_s = 0.0;
  EXPECT_THROW(SafetyFilter(bad, kPeriod), ConfigError);
  EXPECT_THROW(SafetyFilter(limits(), 0.0), ConfigError);
}

TEST(SafetyFilter, AFailedResetLeavesNothingToEmit) {
  SafetyFilter f(limits(), kPeriod);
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
  SafetyFilter f(limits(), kPeriod);
  RobotState s = start();
  s.pose.orientation.coeffs() << 1e200, 0.0, 0.0, 1e200;  // x y z w
  f.reset(s);
  EXPECT_NEAR(f.last_command()[kQx], std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(f.last_command()[kQw], std::sqrt(0.5), 1e-15);
}

TEST(SafetyFilter, HugeFiniteTargetQuaternionsAreNormalisedNotZeroed) {
  SafetyFilter f(limits(), kPeriod);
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
  SafetyFilter f(limits(), kPeriod);  // 0.5 rad per command, starting at the identity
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
  EXPECT_THROW(SafetyFilter(huge, kPeriod), ConfigError);
}

// Property: whatever arrives, what leaves is finite, in the box and within the rate limits.
TEST(SafetyFilter, PropertyNothingUnsafeEverLeaves) {
  const SafetyLimits l = limits();
  SafetyFilter f(l, kPeriod);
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
    ASSERT_LE((c.head<3>() - previous.head<3>()).norm(), f.max_step_m() * (1 + 1e-12)) << i;
    ASSERT_GE(c[kGripper], 0.0);
    ASSERT_LE(c[kGripper], 1.0);
    ASSERT_LE(std::abs(c[kGripper] - previous[kGripper]),
              l.max_gripper_speed_per_s * kPeriod * (1 + 1e-12));
    ASSERT_NEAR(c.segment<4>(kQx).norm(), 1.0, 1e-12);
    if (!target.allFinite()) {
      ASSERT_EQ(c, previous);
      ++held;
    }
    previous = c;
  }
  EXPECT_GT(held, 10000);  // the special values were exercised
}

TEST(SeparationLimits, AllowedSpeedLetsTheArmStopBeforeTheProtectiveDistance) {
  const SeparationLimits s{
      .protective_distance_m = 0.08, .reaction_time_s = 0.1, .max_deceleration_m_s2 = 2.0};
  // ISO/TS 15066 (5.5.4) with T_s = v_r / a: S_p = v_h (T_r + T_s) + v_r T_r + v_r^2/(2a) + C
  for (const double v_h : {0.0, 0.5, 1.6}) {
    for (const double d : {0.2, 0.5, 1.0}) {
      const double v = s.allowed_speed(d, v_h);
      const double stop = v_h * (0.1 + v / 2.0) + v * 0.1 + v * v / 4.0 + 0.08;
      if (v > 0.0) {
        EXPECT_NEAR(stop, d, 1e-12) << v_h << " " << d;
      } else {
        EXPECT_GE(0.08 + v_h * 0.1, d - 1e-12);  // no room left even before moving
      }
    }
  }
  EXPECT_NEAR(s.allowed_speed(0.5, 0.0), 2.0 * (std::sqrt(0.43) - 0.1), 1e-12);  // by hand
  EXPECT_EQ(s.allowed_speed(0.08, 0.0), 0.0);                       // at the protective distance
  EXPECT_EQ(s.allowed_speed(0.05, 0.0), 0.0);                       // inside it
  EXPECT_LT(s.allowed_speed(0.5, 1.0), s.allowed_speed(0.5, 0.0));  // an approaching hand
  EXPECT_EQ(SeparationLimits{.min_hand_speed_m_s = 1.6}.allowed_speed(0.2, 0.0),
            SeparationLimits{}.allowed_speed(0.2, 1.6));
}

TEST(SafetyFilter, SpeedLimitsAreConvertedToStepsByTheControlPeriod) {
  for (const double period : {0.1, 0.02}) {
    SafetyFilter f(limits(), period);
    f.reset(start());
    StateVector target = start().vector();
    target[kX] += 0.3;
    target[kGripper] = 1.0;
    const FilteredCommand out = f.filter(target);
    EXPECT_NEAR(out.command[kX] - start().pose.position.x(), 0.2 * period, 1e-15) << period;
    EXPECT_NEAR(out.command[kGripper] - 0.5, 1.0 * period, 1e-15) << period;
    EXPECT_NEAR(f.max_step_m(), 0.2 * period, 1e-15);
  }
}

TEST(SafetyFilter, TheTargetStopsAtTheTrackingBoundAheadOfAStalledArm) {
  SafetyLimits l = limits();
  l.tracking_bound_m = 0.05;
  SafetyFilter f(l, kPeriod);
  f.reset(start());
  const Eigen::Vector3d arm = start().pose.position;  // stalled: never moves
  StateVector target = start().vector();
  std::vector<double> leads;
  for (int i = 0; i < 6; ++i) {
    target[kX] += 0.02;  // the chunk keeps going, 2 cm per command
    const FilteredCommand out = f.filter(target, MeasuredScene{arm, {}});
    leads.push_back((out.command.head<3>() - arm).norm());
    if (i >= 2) {
      ASSERT_FALSE(out.events.empty());
      EXPECT_EQ(out.events.back().kind, SafetyEventKind::kTrackingBound);
    }
  }
  // 2, 4 cm, then it stops at the 5 cm bound and holds there
  const std::vector<double> expected{0.02, 0.04, 0.05, 0.05, 0.05, 0.05};
  for (std::size_t i = 0; i < leads.size(); ++i) EXPECT_NEAR(leads[i], expected[i], 1e-12) << i;
}

TEST(SafetyFilter, AfterTheArmWasPushedAwayTheTargetFollowsItAtTheSpeedLimit) {
  SafetyLimits l = limits();
  l.tracking_bound_m = 0.05;
  SafetyFilter f(l, kPeriod);
  f.reset(start());
  const Eigen::Vector3d pushed = start().pose.position + Eigen::Vector3d(0.0, 0.2, 0.0);
  double previous_y = start().pose.position.y();
  for (int i = 0; i < 10; ++i) {
    const FilteredCommand out = f.filter(start().vector(), MeasuredScene{pushed, {}});
    const double y = out.command[kY];
    // 2 cm per command toward the arm until the target is at the bound (15 cm), then it stays
    EXPECT_NEAR(y - previous_y, i < 7 ? 0.02 : i == 7 ? 0.01 : 0.0, 1e-12) << i;
    EXPECT_LE((out.command.head<3>() - pushed).norm(), i < 7 ? 1.0 : 0.05 + 1e-12);
    previous_y = y;
  }
}

TEST(SafetyFilter, MotionTowardAHandSlowsToAStopAtTheProtectiveDistance) {
  SafetyLimits l = limits();
  l.max_linear_speed_m_s = 1.0;  // 10 cm per command: the separation limit is what binds
  l.separation = {
      .protective_distance_m = 0.08, .reaction_time_s = 0.1, .max_deceleration_m_s2 = 2.0};
  SafetyFilter f(l, kPeriod);
  f.reset(start());
  Eigen::Vector3d arm = start().pose.position;
  const Eigen::Vector3d hand = arm + Eigen::Vector3d(0.0, 0.4, 0.0);  // at the box's edge
  const std::vector<Eigen::Vector3d> hands{hand};
  StateVector toward = start().vector();
  toward.head<3>() = hand;  // the chunk goes straight into the hand
  double previous_distance = 0.4;
  for (int i = 0; i < 60; ++i) {
    const FilteredCommand out = f.filter(toward, MeasuredScene{arm, hands, 0.1 * i});
    const double distance = (hand - arm).norm();
    const double lead = (out.command.head<3>() - arm).dot((hand - arm) / distance);
    // the first measurement has no speed yet: the hand is taken to approach at 1.6 m/s
    const double hand_speed = i == 0 ? l.separation.unknown_hand_speed_m_s : 0.0;
    ASSERT_LE(lead, l.separation.allowed_speed(distance, hand_speed) * kPeriod + 1e-12) << i;
    arm = out.command.head<3>();  // an arm that tracks perfectly
    ASSERT_LE((hand - arm).norm(), previous_distance + 1e-12);
    previous_distance = (hand - arm).norm();
  }
  EXPECT_NEAR(previous_distance, 0.08, 2e-3);  // it stopped at the protective distance
  // moving away from the hand is not limited
  StateVector away = start().vector();
  away.head<3>() = arm - Eigen::Vector3d(0.0, 0.05, 0.0);
  const FilteredCommand back = f.filter(away, MeasuredScene{arm, hands, 6.0});
  EXPECT_NEAR((back.command.head<3>() - away.head<3>()).norm(), 0.0, 1e-12);
  // a hand approaching the arm at 1 m/s makes the allowed lead smaller than a still one
  SafetyFilter g(l, kPeriod);
  RobotState s = start();
  g.reset(s);
  const std::vector<Eigen::Vector3d> far{hand};
  (void)g.filter(s.vector(), MeasuredScene{s.pose.position, far, 0.0});
  const std::vector<Eigen::Vector3d> closer{hand - Eigen::Vector3d(0.0, 0.1, 0.0)};
  StateVector near = s.vector();
  near.head<3>() = closer[0];
  const FilteredCommand slow = g.filter(near, MeasuredScene{s.pose.position, closer, 0.1});
  EXPECT_NEAR(slow.command[kY] - s.pose.position.y(),
              l.separation.allowed_speed(0.3, 1.0) * kPeriod, 1e-12);
}

// a 10 Hz tracker under 15 Hz commands repeats every third sample: the hand approaching at 1 m/s
// must not read as standing still on those ticks (the speed is the window's largest)
TEST(SafetyFilter, ARepeatedHandSampleDoesNotReadAsAStillHand) {
  SafetyLimits l = limits();
  l.max_linear_speed_m_s = 1.0;
  const double period = 1.0 / 15.0;
  SafetyFilter f(l, period);
  f.reset(start());
  const Eigen::Vector3d arm = start().pose.position;
  const Eigen::Vector3d from = arm + Eigen::Vector3d(0.0, 1.0, 0.0);
  int repeated = 0;
  for (int i = 0; i < 12; ++i) {
    const double now = i * period;
    const double sampled = std::floor(now / 0.1 + 1e-9) * 0.1;  // the tracker's newest sample
    const std::vector<Eigen::Vector3d> hands{from - Eigen::Vector3d(0.0, sampled, 0.0)};
    StateVector toward = start().vector();
    toward.head<3>() = hands[0];
    const FilteredCommand out = f.filter(toward, MeasuredScene{arm, hands, now});
    const double distance = (hands[0] - arm).norm();
    const double lead = (out.command.head<3>() - arm).dot((hands[0] - arm) / distance);
    // from the first sample that shows the motion on, at least the true speed
    if (i >= 2) {
      ASSERT_LE(lead, l.separation.allowed_speed(distance, 1.0 - 1e-9) * period) << i;
    }
    if (i >= 2 && std::floor((now - period) / 0.1 + 1e-9) * 0.1 == sampled) ++repeated;
  }
  EXPECT_GE(repeated, 3);
}

TEST(SafetyFilter, ALostHandIsAssumedToApproachFromWhereItWasLastSeen) {
  SafetyLimits l = limits();
  l.max_linear_speed_m_s = 1.0;
  SafetyFilter f(l, kPeriod);
  f.reset(start());
  const Eigen::Vector3d arm = start().pose.position;
  const Eigen::Vector3d hand = arm + Eigen::Vector3d(0.0, 0.9, 0.0);
  StateVector toward = start().vector();
  toward.head<3>() = arm + Eigen::Vector3d(0.0, 0.1, 0.0);
  const std::vector<Eigen::Vector3d> seen{hand};
  for (int i = 0; i < 3; ++i) (void)f.filter(toward, MeasuredScene{arm, seen, 0.1 * i});
  // a still hand 0.9 m away allows the whole 0.1 m step
  EXPECT_NEAR(f.filter(toward, MeasuredScene{arm, seen, 0.3}).command.y(), arm.y() + 0.1, 1e-12);
  const std::vector<Eigen::Vector3d> lost{Eigen::Vector3d::Constant(std::nan(""))};
  const std::vector<Eigen::Vector3d> none;
  for (const auto* hands : {&lost, &none}) {
    SafetyFilter g = f;
    for (int i = 1; i <= 3; ++i) {
      const double unseen = 0.1 * i;
      const double reach = std::max(0.0, 0.9 - l.separation.unknown_hand_speed_m_s * unseen);
      const double allowed =
          l.separation.allowed_speed(reach, l.separation.unknown_hand_speed_m_s) * kPeriod;
      // it may be anywhere within 1.6 m/s x the time unseen: sideways motion is limited too
      SafetyFilter sideways = g;
      StateVector side = start().vector();
      side.head<3>() = arm + Eigen::Vector3d(0.1, 0.0, 0.0);
      const FilteredCommand aside = sideways.filter(side, MeasuredScene{arm, *hands, 0.3 + unseen});
      EXPECT_NEAR((aside.command.head<3>() - arm).norm(), allowed, 1e-12) << unseen << " s unseen";
      const FilteredCommand out = g.filter(toward, MeasuredScene{arm, *hands, 0.3 + unseen});
      EXPECT_NEAR(out.command.y() - arm.y(), allowed, 1e-12)
          << hands->size() << " hands, " << unseen << " s unseen";
      ASSERT_FALSE(out.events.empty());
      EXPECT_NE(out.events.back().detail.find("hand 0 (not seen for"), std::string::npos)
          << out.events.back().detail;
    }
    // seen again, still where it was: its own (zero) speed again once two samples are in
    (void)g.filter(toward, MeasuredScene{arm, seen, 0.7});
    EXPECT_NEAR(g.filter(toward, MeasuredScene{arm, seen, 0.8}).command.y(), arm.y() + 0.1, 1e-12);
  }
}

TEST(SafetyLimits, EveryFieldIsValidatedByName) {
  // one field changed from the defaults
  const auto message = [](auto change) {
    SafetyLimits l;
    change(l);
    try {
      l.validate();
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("valid");
  };
  const auto names = [&](auto change, const char* field) {
    return message(change).find(field) != std::string::npos;
  };
  EXPECT_EQ(message([](SafetyLimits&) {}), "valid");
  EXPECT_TRUE(names([](SafetyLimits& l) { l.max_linear_speed_m_s = -1.0; },
                    "safety.max_linear_speed_m_s must be > 0 m/s, got -1"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.max_angular_speed_rad_s = 0.0; },
                    "safety.max_angular_speed_rad_s"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.max_gripper_speed_per_s = std::nan(""); },
                    "safety.max_gripper_speed_per_s"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.tracking_bound_m = 0.0; }, "safety.tracking_bound_m"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.separation.max_deceleration_m_s2 = 0.0; },
                    "safety.separation.max_deceleration_m_s2"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.separation.protective_distance_m = -0.1; },
                    "safety.separation.protective_distance_m"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.separation.speed_window_s = -0.1; },
                    "safety.separation.speed_window_s"));
  EXPECT_TRUE(names([](SafetyLimits& l) { l.workspace_min.x() = 2.0; }, "safety.workspace_min"));
}

TEST(SafetyLimits, AnnouncedInSiUnitsWithTheirPerCommandSteps) {
  const nlohmann::json j = to_json(SafetyLimits{}, 1.0 / 15.0);
  EXPECT_DOUBLE_EQ(j["max_linear_speed_m_s"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(j["per_command"]["max_step_m"].get<double>(), 1.0 / 15.0);
  EXPECT_DOUBLE_EQ(j["per_command"]["max_rotation_rad"].get<double>(), 1.5 / 15.0);
  EXPECT_DOUBLE_EQ(j["tracking_bound_m"].get<double>(), 0.10);
  EXPECT_TRUE(j["separation"]["enabled"].get<bool>());
  EXPECT_DOUBLE_EQ(j["separation"]["unknown_hand_speed_m_s"].get<double>(), 1.6);
  EXPECT_DOUBLE_EQ(j["separation"]["speed_window_s"].get<double>(), 0.3);
}

}  // namespace
}  // namespace tandem
