#include "tandem/runtime/controller.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <thread>

#include "tandem/core/error.hpp"

namespace tandem {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A robot on an injected clock: time moves only in wait_until(), and the arm then moves toward
// its last command at no more than arm_speed (0: stalled), never overshooting.
class FakeRobot final : public Robot {
 public:
  double time = 0.0;
  Eigen::Vector3d arm{0.4, 0.0, 0.3};
  double arm_speed = 1e9;
  std::vector<Eigen::Vector3d> hands;
  Eigen::Vector3d hand_velocity = Eigen::Vector3d::Zero();
  double report_delay = 0.0;  // how old the observations are
  bool report_nan = false;
  bool fail_commands = false;  // command() throws, as a driver that lost the arm
  StateVector target = StateVector::Zero();
  std::vector<StateVector> commands;
  std::vector<Eigen::Vector3d> arm_at_command;
  std::vector<std::vector<Eigen::Vector3d>> hands_at_command;
  std::optional<std::string> stopped;

  FakeRobot() { target.head<3>() = arm, target[kQw] = 1.0, target[kGripper] = 1.0; }

  ObservationFrame observe() override {
    ObservationFrame f;
    f.time = time - report_delay;
    f.robot.pose.position = arm;
    f.robot.gripper = 1.0;
    if (report_nan) f.robot.pose.position.x() = kNaN;
    f.features["eef_pos"] = f.robot.pose.position.cast<float>();
    f.hands = hands;
    return f;
  }
  void command(const StateVector& t) override {
    if (fail_commands) throw Error("the arm's driver lost the connection");
    commands.push_back(t);
    arm_at_command.push_back(arm);
    hands_at_command.push_back(hands);
    target = t;
  }
  double now() override { return time; }
  RobotStatus wait_until(double t) override {
    const double dt = std::max(0.0, t - time);
    time = std::max(time, t);
    const Eigen::Vector3d to_go = target.head<3>() - arm;
    const double reach = arm_speed * dt;
    arm += to_go.norm() <= reach ? to_go : Eigen::Vector3d(to_go * (reach / to_go.norm()));
    for (Eigen::Vector3d& h : hands) h += hand_velocity * dt;
    return RobotStatus::kRunning;
  }
  void emergency_stop(const std::string& reason) noexcept override { stopped = reason; }
  void set_cameras(const std::vector<Camera>&) override {}
};

// Chunks from a function of (call, reference); records what each call saw.
class ScriptedPolicy final : public ChunkPolicy {
 public:
  using Script = std::function<ActionChunk(int call, const ObservationFrame& newest)>;
  explicit ScriptedPolicy(Script script, ActionMask mask = ActionMask::delta_position())
      : script_(std::move(script)), mask_(mask) {}
  ActionMask mask() const override { return mask_; }
  int horizon() const override { return 16; }
  ChunkDecision decide(const std::deque<ObservationFrame>& history, const ChunkContext&,
                       Rng&) override {
    if (gate) {
      std::unique_lock lock(mutex);
      opened.wait(lock, [&] { return open; });
    }
    request_times.push_back(history.back().time);
    history_sizes.push_back(static_cast<int>(history.size()));
    ChunkDecision d;
    d.chunk = script_(calls++, history.back());
    return d;
  }
  void release() {
    {
      std::lock_guard lock(mutex);
      open = true;
    }
    opened.notify_all();
  }

  std::atomic<int> calls{0};
  std::vector<double> request_times;
  std::vector<int> history_sizes;
  bool gate = false;  // decide() waits for release()

 private:
  Script script_;
  ActionMask mask_;
  std::mutex mutex;
  std::condition_variable opened;
  bool open = false;
};

// delta positions `step` apart along x, starting one step ahead
ActionChunk ramp(double step = 0.01) {
  ActionChunk c = ActionChunk::Zero(16, kStateDim);
  for (int h = 0; h < 16; ++h) {
    c(h, kX) = step * (h + 1);
    c(h, kQw) = 1.0;
    c(h, kGripper) = 1.0;
  }
  return c;
}

ControllerConfig config(int t_exec) {
  ControllerConfig c;
  c.executor.t_exec = t_exec;
  return c;
}

TEST(ControllerConfig, ValidatesEveryFieldByName) {
  const auto fails_naming = [](auto change, const char* field) {
    ControllerConfig c;
    change(c);
    try {
      c.validate();
    } catch (const ConfigError& e) {
      return std::string(e.what()).find(field) != std::string::npos;
    }
    return false;
  };
  EXPECT_NO_THROW(ControllerConfig{}.validate());
  EXPECT_TRUE(fails_naming([](ControllerConfig& c) { c.observations_per_command = 0; },
                           "controller.observations_per_command"));
  EXPECT_TRUE(fails_naming([](ControllerConfig& c) { c.max_observation_age_s = -1.0; },
                           "controller.max_observation_age_s"));
  EXPECT_TRUE(fails_naming([](ControllerConfig& c) { c.max_tick_gap_s = 0.01; },
                           "controller.max_tick_gap_s"));
  EXPECT_TRUE(fails_naming([](ControllerConfig& c) { c.max_reply_age_s = 0.0; },
                           "controller.max_reply_age_s"));
  EXPECT_TRUE(
      fails_naming([](ControllerConfig& c) { c.history_s = kNaN; }, "controller.history_s"));
  EXPECT_TRUE(fails_naming([](ControllerConfig& c) { c.limits.tracking_bound_m = -0.1; },
                           "safety.tracking_bound_m"));
  EXPECT_TRUE(fails_naming([](ControllerConfig& c) { c.executor.t_exec = 40; }, "executor.t_exec"));
}

TEST(Controller, RunsTheChunksOnTheRobotClockWithOneCommandPerTwoObservations) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  ControllerConfig c = config(4);
  c.observations_per_command = 2;  // ticks every 0.05 s, commands every 0.1 s
  Rng rng(0);
  Controller controller(c, policy, robot, rng);
  controller.reset();
  std::vector<ControlTick> ticks;
  controller.run([&](const ControlTick& t) {
    ticks.push_back(t);
    return ticks.size() < 16;
  });
  ASSERT_EQ(ticks.size(), 16u);
  ASSERT_EQ(robot.commands.size(), 8u);
  for (std::size_t i = 0; i < ticks.size(); ++i) {
    EXPECT_NEAR(ticks[i].time, 0.05 * static_cast<double>(i), 1e-12);
    EXPECT_EQ(ticks[i].command_tick, i % 2 == 0);
  }
  // a perfect arm: chunk 0 from x = 0.4 gives 0.41 .. 0.44; chunk 1 is asked at 0.44, starts at
  // t_s* = 1 (0.45 is nearest the last command among 0.45, 0.46, 0.47) and gives 0.45 .. 0.48
  for (int k = 0; k < 8; ++k) EXPECT_NEAR(robot.commands[k][kX], 0.41 + 0.01 * k, 1e-12) << k;
  EXPECT_EQ(policy.calls, 2);
  ASSERT_EQ(policy.request_times.size(), 2u);
  EXPECT_NEAR(policy.request_times[1], 0.4, 1e-12);
  EXPECT_EQ(policy.history_sizes[1], 9);  // every observation tick since the start
  EXPECT_EQ(ticks[9].chunk, 1);
  EXPECT_EQ(controller.stats().chunks, 2);
  EXPECT_EQ(controller.stats().deadline_misses, 0);
}

TEST(Controller, OnAWorkerTheLatencyIsMeasuredOnTheRobotClockAndTheNextRequestComesEarlier) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  policy.gate = true;
  ControllerConfig c = config(4);
  c.executor.mode = InferenceMode::kAsync;  // with latency 0 at first: ask at the last action
  c.inference = InferenceThread::kWorker;
  Rng rng(0);
  Controller controller(c, policy, robot, rng);
  controller.reset();
  // the first request goes out at t = 0; the reply takes three ticks
  for (int i = 0; i < 3; ++i) {
    const ControlTick t = controller.tick();
    EXPECT_TRUE(t.holding);
    EXPECT_TRUE(controller.inference_pending());
    (void)robot.wait_until(robot.time + 0.1);
  }
  policy.release();
  while (controller.inference_pending()) std::this_thread::yield();
  const ControlTick arrived = controller.tick();  // t = 0.3
  EXPECT_FALSE(arrived.holding);
  ASSERT_EQ(controller.stats().inference_latency_s.size(), 1u);
  EXPECT_NEAR(controller.stats().inference_latency_s[0], 0.3, 1e-12);
  // the executor now asks 0.3 s + one period ahead: with 3 actions left, at the very next tick
  (void)robot.wait_until(robot.time + 0.1);
  (void)controller.tick();
  while (controller.inference_pending()) std::this_thread::yield();
  ASSERT_EQ(policy.request_times.size(), 2u);
  EXPECT_NEAR(policy.request_times[1], 0.4, 1e-12);
}

TEST(Controller, ALateTickSkipsTheDeadlinesItMissedInsteadOfBurstingThroughThem) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  Rng rng(0);
  Controller controller(config(8), policy, robot, rng);
  controller.reset();
  std::vector<double> times;
  controller.run([&](const ControlTick& t) {
    times.push_back(t.time);
    if (times.size() == 4) robot.time += 0.35;  // the loop stalls for 0.35 s after t = 0.3
    return times.size() < 7;
  });
  const std::vector<double> expected{0.0, 0.1, 0.2, 0.3, 0.65, 0.75, 0.85};
  ASSERT_EQ(times.size(), expected.size());
  for (std::size_t i = 0; i < times.size(); ++i) EXPECT_NEAR(times[i], expected[i], 1e-9) << i;
  EXPECT_EQ(controller.stats().deadline_misses, 1);
  EXPECT_NEAR(controller.stats().lateness_s[4], 0.25, 1e-9);
}

TEST(Controller, NonFiniteStaleOrJumpingInputHoldsTheLastCommandAndSaysWhy) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  Rng rng(0);
  Controller controller(config(8), policy, robot, rng);
  controller.reset();
  const auto next = [&](double dt) {
    (void)robot.wait_until(robot.time + dt);
    return controller.tick();
  };
  (void)controller.tick();
  (void)next(0.1);
  const StateVector before = robot.commands.back();
  const auto expect_hold = [&](const ControlTick& t, SafetyEventKind kind, const char* words) {
    EXPECT_TRUE(t.holding);
    ASSERT_FALSE(t.events.empty());
    EXPECT_EQ(t.events.front().kind, kind);
    EXPECT_NE(t.events.front().detail.find(words), std::string::npos) << t.events.front().detail;
    // the last command, or (after a clock jump) the measured pose it re-anchored at, which a
    // perfect arm has reached
    EXPECT_LT((robot.commands.back() - before).norm(), 1e-12);
  };
  robot.report_nan = true;
  expect_hold(next(0.1), SafetyEventKind::kNonFiniteObservation, "non-finite");
  robot.report_nan = false;
  robot.report_delay = 0.5;
  expect_hold(next(0.1), SafetyEventKind::kHold, "0.500 s old");
  robot.report_delay = 0.0;
  expect_hold(next(2.0), SafetyEventKind::kHold, "clock jumped");
  robot.time -= 1.0;  // and back
  expect_hold(controller.tick(), SafetyEventKind::kHold, "clock jumped");
  // then it carries on from the measurement: a fresh chunk, asked from where the arm is
  const int calls = policy.calls;
  const ControlTick resumed = next(0.1);
  EXPECT_FALSE(resumed.holding);
  EXPECT_EQ(policy.calls, calls + 1);
  EXPECT_GE(controller.stats().events.at(SafetyEventKind::kHold), 3);
}

TEST(Controller, AReplyLaterThanMaxReplyAgeIsDroppedAndAskedForAgain) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  policy.gate = true;
  ControllerConfig c = config(4);
  c.executor.mode = InferenceMode::kAsync;
  c.inference = InferenceThread::kWorker;
  c.max_reply_age_s = 0.25;
  Rng rng(0);
  Controller controller(c, policy, robot, rng);
  controller.reset();
  for (int i = 0; i < 3; ++i) {  // the first reply takes three ticks: 0.3 s
    (void)controller.tick();
    (void)robot.wait_until(robot.time + 0.1);
  }
  policy.release();
  while (controller.inference_pending()) std::this_thread::yield();
  const ControlTick late = controller.tick();  // t = 0.3
  EXPECT_TRUE(late.holding);
  EXPECT_EQ(controller.stats().chunks, 0);
  ASSERT_FALSE(late.events.empty());
  EXPECT_EQ(late.events.back().kind, SafetyEventKind::kHold);
  EXPECT_NE(late.events.back().detail.find("came 0.300 s after its request (at most 0.25 s)"),
            std::string::npos)
      << late.events.back().detail;
  while (controller.inference_pending()) std::this_thread::yield();
  ASSERT_EQ(policy.request_times.size(), 2U);  // asked again at once
  EXPECT_NEAR(policy.request_times[1], 0.3, 1e-12);
  (void)robot.wait_until(robot.time + 0.1);
  EXPECT_FALSE(controller.tick().holding);  // 0.1 s: in time
  EXPECT_EQ(controller.stats().chunks, 1);
}

TEST(Controller, RepliesThatKeepComingLateStopTheRobot) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  ControllerConfig c = config(4);
  c.inference = InferenceThread::kWorker;
  c.max_reply_age_s = 0.25;
  Rng rng(0);
  Controller controller(c, policy, robot, rng);
  controller.reset();
  (void)controller.tick();  // asks at t = 0
  try {
    for (int i = 0; i < 5; ++i) {
      while (controller.inference_pending()) std::this_thread::yield();
      (void)robot.wait_until(robot.time + 0.3);
      (void)controller.tick();  // a reply 0.3 s after its request: dropped, asked again
    }
    ADD_FAILURE() << "late replies were dropped for ever";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("3 policy replies in a row came more than 0.25 s"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(policy.calls, 3);
  EXPECT_TRUE(robot.stopped.has_value());
}

TEST(Controller, APolicyThatAlwaysFailsIsRaisedEvenWhenHoldsComeBetweenItsReplies) {
  FakeRobot robot;
  ScriptedPolicy policy(
      [](int, const ObservationFrame&) -> ActionChunk { throw DataError("the network is down"); });
  ControllerConfig c = config(8);
  c.inference = InferenceThread::kWorker;
  Rng rng(0);
  Controller controller(c, policy, robot, rng);
  controller.reset();
  EXPECT_THROW(
      {
        for (int i = 0; i < 10; ++i) {
          robot.report_delay = 0.0;
          (void)controller.tick();  // asks
          while (controller.inference_pending()) std::this_thread::yield();
          robot.report_delay = 0.5;  // a stale tick holds before the failed reply is read
          (void)robot.wait_until(robot.time + 0.1);
          (void)controller.tick();
          (void)robot.wait_until(robot.time + 0.1);
        }
      },
      DataError);
  EXPECT_EQ(policy.calls, 3);
  ASSERT_TRUE(robot.stopped.has_value());
  EXPECT_EQ(*robot.stopped, "the policy failed");
}

TEST(Controller, AResetOnAStaleMeasurementCommandsNothingUntilAFreshOne) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  Rng rng(0);
  Controller controller(config(8), policy, robot, rng);
  robot.time = 10.0;
  robot.report_delay = 0.5;  // the pose from before the arm was moved by hand
  try {
    controller.reset();
    ADD_FAILURE() << "a reset started from a 0.5 s old measurement";
  } catch (const SafetyError& e) {
    EXPECT_NE(std::string(e.what()).find("0.5 s old"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(controller.tick().holding);
  EXPECT_TRUE(robot.commands.empty());
  robot.report_delay = 0.0;
  robot.arm = {0.55, 0.1, 0.3};  // where the arm really is
  (void)robot.wait_until(robot.time + 0.1);
  (void)controller.tick();
  ASSERT_EQ(robot.commands.size(), 1U);
  EXPECT_LT((robot.commands[0].head<3>() - robot.arm).norm(), 0.02);  // from the fresh pose
}

TEST(Controller, ARobotAdapterFailureStopsTheRobotOnceAndIsRaised) {
  FakeRobot robot;
  ScriptedPolicy policy([](int, const ObservationFrame&) { return ramp(); });
  Rng rng(0);
  Controller controller(config(8), policy, robot, rng);
  controller.reset();
  robot.fail_commands = true;
  EXPECT_THROW((void)controller.tick(), Error);
  ASSERT_TRUE(robot.stopped.has_value());
  EXPECT_EQ(*robot.stopped, "the controller stopped: the arm's driver lost the connection");
}

TEST(Controller, AFailedReplyFromBeforeAHoldDoesNotStopTheRobot) {
  FakeRobot robot;
  ScriptedPolicy policy([](int call, const ObservationFrame&) -> ActionChunk {
    if (call == 0) throw DataError("the network is down");
    return ramp();
  });
  policy.gate = true;
  ControllerConfig c = config(8);
  c.inference = InferenceThread::kWorker;
  Rng rng(0);
  Controller controller(c, policy, robot, rng);
  controller.reset();
  (void)controller.tick();  // asks
  (void)robot.wait_until(robot.time + 0.1);
  robot.report_nan = true;  // a hold: whatever is in flight belongs to before it
  EXPECT_TRUE(controller.tick().holding);
  robot.report_nan = false;
  policy.release();
  while (controller.inference_pending()) std::this_thread::yield();
  for (int i = 0; i < 5; ++i) {
    (void)robot.wait_until(robot.time + 0.1);
    (void)controller.tick();
    while (controller.inference_pending()) std::this_thread::yield();
  }
  EXPECT_FALSE(robot.stopped.has_value());
  EXPECT_GE(controller.stats().chunks, 1);
}

TEST(Controller, APolicyFailureStopsTheRobotAndIsRaised) {
  for (const InferenceThread where : {InferenceThread::kInline, InferenceThread::kWorker}) {
    FakeRobot robot;
    ScriptedPolicy policy([](int, const ObservationFrame&) -> ActionChunk {
      throw DataError("the network is down");
    });
    ControllerConfig c = config(8);
    c.inference = where;
    Rng rng(0);
    Controller controller(c, policy, robot, rng);
    controller.reset();
    EXPECT_THROW(
        {
          for (int i = 0; i < 1000; ++i) {
            (void)controller.tick();
            while (controller.inference_pending()) std::this_thread::yield();
            (void)robot.wait_until(robot.time + 0.1);
          }
        },
        DataError);
    ASSERT_TRUE(robot.stopped.has_value());
    EXPECT_EQ(*robot.stopped, "the policy failed");  // the first reason, not the tick's
  }
}

// Property: random chunks (NaN, huge, far away, reversed) on an arm that lags, stalls or is
// pushed, with NaN reports and a hand walking in: every command is finite, in the box, within
// the per-command limits of the previous one (plus a separation brake toward the arm), within the
// tracking bound of the measured arm, and never leads toward a hand inside the protective distance.
TEST(Controller, PropertyNothingUnsafeEverReachesTheRobot) {
  for (const double arm_speed : {0.3, 0.0, 2.0}) {
    FakeRobot robot;
    robot.arm_speed = arm_speed;
    robot.hands = {Eigen::Vector3d(0.4, 0.8, 0.3)};
    Rng script_rng(static_cast<std::uint64_t>(arm_speed * 10) + 7);
    ScriptedPolicy policy([&](int call, const ObservationFrame&) {
      ActionChunk chunk(16, kStateDim);
      for (Eigen::Index i = 0; i < chunk.size(); ++i) {
        const double u = script_rng.uniform();
        chunk.data()[i] = u < 0.01   ? kNaN
                          : u < 0.02 ? std::numeric_limits<double>::infinity()
                          : u < 0.05 ? 1e300
                          : u < 0.3  ? 3.0 * script_rng.normal()   // far away
                                     : 0.05 * script_rng.normal();  // nearby
      }
      if (call % 3 == 0) chunk = chunk.colwise().reverse().eval();
      return chunk;
    });
    ControllerConfig c = config(4);
    c.executor.speed = 1.5;
    const SafetyLimits& l = c.limits;
    Rng rng(1);
    Controller controller(c, policy, robot, rng);
    controller.reset();
    const double max_step = l.max_linear_speed_m_s * c.executor.control_period();
    const double max_rotation = l.max_angular_speed_rad_s * c.executor.control_period();
    const double max_gripper = l.max_gripper_speed_per_s * c.executor.control_period();
    int ticks = 0;
    int near_hand = 0;
    controller.run([&](const ControlTick& t) {
      const std::size_t k = robot.commands.size() - 1;
      const StateVector& cmd = robot.commands[k];
      const StateVector& prev = k > 0 ? robot.commands[k - 1] : cmd;
      const Eigen::Vector3d& arm = robot.arm_at_command[k];
      EXPECT_TRUE(cmd.allFinite());
      EXPECT_TRUE((cmd.head<3>().array() >= l.workspace_min.array()).all());
      EXPECT_TRUE((cmd.head<3>().array() <= l.workspace_max.array()).all());
      const bool brake = std::any_of(t.events.begin(), t.events.end(), [](const SafetyEvent& e) {
        return e.kind == SafetyEventKind::kSeparation;
      });
      const double step = (cmd.head<3>() - prev.head<3>()).norm();
      // a separation brake may pull the target back toward the arm by up to the tracking bound
      EXPECT_LE(step, (brake ? max_step + l.tracking_bound_m : max_step) * (1 + 1e-9)) << ticks;
      const Eigen::Quaterniond q(cmd[kQw], cmd[kQx], cmd[kQy], cmd[kQz]);
      const Eigen::Quaterniond q0(prev[kQw], prev[kQx], prev[kQy], prev[kQz]);
      EXPECT_LE(q0.angularDistance(q), max_rotation * (1 + 1e-9));
      EXPECT_LE(std::abs(cmd[kGripper] - prev[kGripper]), max_gripper * (1 + 1e-9));
      EXPECT_LE((cmd.head<3>() - arm).norm(), l.tracking_bound_m + 1e-9) << ticks;
      for (const Eigen::Vector3d& hand : robot.hands_at_command[k]) {
        const double d = (hand - arm).norm();
        if (d <= l.separation.protective_distance_m) {
          ++near_hand;
          EXPECT_LE((cmd.head<3>() - arm).dot((hand - arm) / d), 1e-9) << ticks;
        }
      }
      // now and then: a NaN report, or the arm pushed 5 cm (inside the box)
      const double u = script_rng.uniform();
      robot.report_nan = u < 0.02;
      if (u > 0.995 && robot.arm.y() < 0.9) robot.arm.y() += 0.05;
      // after 1500 ticks the person reaches for the arm at 0.2 m/s and stops 3 cm from it
      const Eigen::Vector3d to_arm = robot.arm - robot.hands[0];
      if (++ticks > 1500) {
        robot.hand_velocity = to_arm.norm() > 0.03 ? Eigen::Vector3d(0.2 * to_arm.normalized())
                                                   : Eigen::Vector3d::Zero();
      }
      return ticks < 4000 && !::testing::Test::HasFailure();
    });
    if (arm_speed > 0.0) {
      EXPECT_GT(near_hand, 0) << "the hand never came near: the check did not run";
    }

    const auto& events = controller.stats().events;
    EXPECT_TRUE(events.contains(SafetyEventKind::kNonFiniteAction));
    if (arm_speed < 1.0) {
      EXPECT_TRUE(events.contains(SafetyEventKind::kTrackingBound));  // the arm fell behind
    }
    if (arm_speed > 0.0) {
      EXPECT_TRUE(events.contains(SafetyEventKind::kSeparation));
    }
  }
}

}  // namespace
}  // namespace tandem
