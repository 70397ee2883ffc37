// The simulator behind the Robot interface, driven by the runtime's Controller.

#include "tandem/study/sim_robot.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <limits>

#include "oracle.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/error.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/runtime/controller.hpp"

namespace tandem {
namespace {

sim::EnvOptions options(double arm_speed) {
  sim::EnvOptions o;
  o.task = "mini-chair";
  o.control_hz = 30.0;  // 2 steps per command at 1.5 x 10 Hz
  o.arm.max_speed = arm_speed;
  return o;
}

TEST(SimRobot, ReportsTheSimulatorsStateCamerasAndHandsOnAClockOfWholeSteps) {
  sim::Env env(options(0.6));
  SimRobot robot(env);
  robot.start(4);
  const int h = env.options().image_height;
  const int w = env.options().image_width;
  robot.set_cameras({{"wrist", h, w}});
  const ObservationFrame f = robot.observe();
  EXPECT_EQ(f.time, 0.0);
  EXPECT_EQ(f.robot.vector(), env.observe().robot.vector());
  ASSERT_EQ(f.hands.size(), 2u);
  EXPECT_EQ(f.hands[1], env.observe().hands[1].position);
  // in simulated time a frame renders its cameras when read, with the pixels of its tick
  EXPECT_TRUE(f.images.empty());
  EXPECT_EQ(robot.images_rendered(), 0);
  const Image live = env.render("wrist");
  ASSERT_NE(f.image("wrist_image"), nullptr);
  EXPECT_EQ(f.image("wrist_image")->pixels, live.pixels);
  EXPECT_EQ(f.image("wrist_image")->width, w);
  EXPECT_EQ(f.image("scene_image"), nullptr);  // not asked for
  EXPECT_EQ(robot.images_rendered(), 1);       // once, however often it is read
  // a policy trained on other images is refused by name and size, as is an unknown camera
  try {
    robot.set_cameras({{"wrist", h / 2, w}});
    ADD_FAILURE() << "a camera at another size was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(
                  fmt::format("camera \"wrist\" at {} x {} (height x width), the simulator "
                              "renders {} x {}",
                              h / 2, w, h, w)),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(robot.set_cameras({{"ceiling", h, w}}), ConfigError);
  const sim::EnvOptions sized =
      with_camera_size(env.options(), {{"scene", 40, 52}, {"wrist", 40, 52}});
  EXPECT_EQ(sized.image_height, 40);
  EXPECT_EQ(sized.image_width, 52);
  EXPECT_THROW((void)with_camera_size(env.options(), {{"scene", 40, 52}, {"wrist", 52, 52}}),
               ConfigError);
  EXPECT_EQ(f.features.at("eef_pos").cast<double>(),
            f.robot.pose.position.cast<float>().cast<double>());
  int steps = 0;
  robot.on_step([&](const sim::StepResult&) { ++steps; });
  EXPECT_EQ(robot.wait_until(1.0 / 30.0), RobotStatus::kRunning);
  EXPECT_EQ(steps, 1);
  EXPECT_EQ(robot.wait_until(0.5 / 30.0), RobotStatus::kRunning);  // already past: no step
  EXPECT_EQ(steps, 1);
  (void)robot.wait_until(10.0 / 30.0);
  EXPECT_EQ(steps, 10);
  EXPECT_NEAR(robot.now(), 10.0 / 30.0, 1e-12);
  robot.emergency_stop("test");
  EXPECT_EQ(robot.wait_until(11.0 / 30.0), RobotStatus::kFinished);
  EXPECT_EQ(robot.stop_reason(), "test");
}

// Random chunks: NaN, huge, far away or reversed.
class RandomChunks final : public ChunkPolicy {
 public:
  explicit RandomChunks(std::uint64_t seed) : rng_(seed) {}
  ActionMask mask() const override { return ActionMask::delta_position(); }
  int horizon() const override { return 16; }
  ChunkDecision decide(const std::deque<ObservationFrame>&, const ChunkContext&, Rng&) override {
    ChunkDecision d;
    d.chunk.resize(16, kStateDim);
    for (Eigen::Index i = 0; i < d.chunk.size(); ++i) {
      const double u = rng_.uniform();
      d.chunk.data()[i] = u < 0.01   ? std::numeric_limits<double>::quiet_NaN()
                          : u < 0.03 ? 1e300
                          : u < 0.2  ? 2.0 * rng_.normal()
                                     : 0.03 * rng_.normal();
    }
    if (++calls_ % 2 == 0) d.chunk = d.chunk.colwise().reverse().eval();
    return d;
  }

 private:
  Rng rng_;
  int calls_ = 0;
};

// Property, on the simulated arm lagging (0.1 m/s) and stalled (0 m/s): every command the
// simulator receives is finite, in the box, within the speed limits of the previous one (or a
// separation brake), within the tracking bound of the measured tool centre point, and never
// leads toward a hand inside the protective distance.
TEST(SimRobot, PropertyTheControllerKeepsEveryLimitOnALaggingOrStalledArm) {
  for (const double arm_speed : {0.1, 0.0}) {
    sim::Env env(options(arm_speed));
    SimRobot robot(env);
    robot.start(7);
    RandomChunks policy(static_cast<std::uint64_t>(arm_speed * 100) + 3);
    ControllerConfig c;
    c.executor.t_exec = 4;
    c.executor.speed = 1.5;
    c.observations_per_command = 2;
    const SafetyLimits& l = c.limits;
    Rng rng(0);
    Controller controller(c, policy, robot, rng);
    controller.reset();
    const double max_step = l.max_linear_speed_m_s * c.executor.control_period();
    StateVector previous = robot.observation().robot.vector();
    int commands = 0;
    controller.run([&](const ControlTick& t) {
      if (!t.command_tick) return true;
      const StateVector& cmd = t.command;
      const Eigen::Vector3d tcp = t.frame.robot.pose.position;
      EXPECT_TRUE(cmd.allFinite());
      EXPECT_TRUE((cmd.head<3>().array() >= l.workspace_min.array()).all());
      EXPECT_TRUE((cmd.head<3>().array() <= l.workspace_max.array()).all());
      const bool brake = std::any_of(t.events.begin(), t.events.end(), [](const SafetyEvent& e) {
        return e.kind == SafetyEventKind::kSeparation;
      });
      EXPECT_LE((cmd.head<3>() - previous.head<3>()).norm(),
                (brake ? max_step + l.tracking_bound_m : max_step) * (1 + 1e-9));
      EXPECT_LE((cmd.head<3>() - tcp).norm(), l.tracking_bound_m + 1e-9);
      for (const Eigen::Vector3d& hand : t.frame.hands) {
        const double d = (hand - tcp).norm();
        if (d <= l.separation.protective_distance_m) {
          EXPECT_LE((cmd.head<3>() - tcp).dot((hand - tcp) / d), 1e-9);
        }
      }
      previous = cmd;
      return ++commands < 900 && !::testing::Test::HasFailure();  // 60 s
    });
    EXPECT_EQ(commands, 900);
    EXPECT_TRUE(controller.stats().events.contains(SafetyEventKind::kTrackingBound)) << arm_speed;
    EXPECT_TRUE(controller.stats().events.contains(SafetyEventKind::kNonFiniteAction));
  }
}

// `tandem run --robot sim`: the Controller in real time, inference on its own thread
TEST(TandemRun, RunsInRealTimeThenReportsTheLoopTheTaskAndWritesTheLog) {
  const std::string policy = test::tiny_policy("mini-chair", PolicyType::kDit).string();
  const std::filesystem::path log = std::filesystem::path(test::temp_dir()) / "run.h5";
  const test::CliResult r =
      test::run_cli("run --robot sim --policy " + policy +
                    " --duration 2 --speed 1.5 --t-exec 4 --out " + log.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* line : {"safety: workspace", "1 m/s (0.0667 m per command at 15 Hz)",
                           "control loop:", "tick lateness: median", "deadline misses",
                           "inference: ", "task: 0/", "log -> "}) {
    EXPECT_NE(r.output.find(line), std::string::npos) << line << "\n" << r.output;
  }
  // one logged frame per controller tick
  const std::size_t at = r.output.find("control loop: ");
  ASSERT_NE(at, std::string::npos);
  const long ticks = std::stol(r.output.substr(at + 14));
  const Dataset dataset(log);
  ASSERT_EQ(dataset.demos().size(), 1u);
  EXPECT_EQ(static_cast<long>(dataset.read(dataset.demos()[0]).timestamps.size()), ticks);
  EXPECT_GT(ticks, 10);
}

TEST(TandemRun, RefusesOtherRobotsAndLimitsThatAreNotPositive) {
  const std::string policy = test::tiny_policy("mini-chair", PolicyType::kDit).string();
  const test::CliResult franka = test::run_cli("run --robot franka --policy " + policy);
  EXPECT_NE(franka.exit_code, 0);
  EXPECT_NE(franka.output.find("only \"sim\" is built in"), std::string::npos) << franka.output;
  const test::CliResult zero =
      test::run_cli("run --robot sim --duration 1 --max-speed 0 --policy " + policy);
  EXPECT_NE(zero.exit_code, 0);
  EXPECT_NE(zero.output.find("safety.max_linear_speed_m_s must be > 0 m/s, got 0"),
            std::string::npos)
      << zero.output;
  const test::CliResult bound =
      test::run_cli("run --robot sim --duration 1 --tracking-bound -1 --policy " + policy);
  EXPECT_NE(bound.output.find("safety.tracking_bound_m"), std::string::npos) << bound.output;
}

}  // namespace
}  // namespace tandem
